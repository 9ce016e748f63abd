"""Body-segment parameters: packaged tables (Plagenhoef 1983, Winter 2009, de Leva 1996) and the sagittal set.

The tables are CSV files in ``mocap_id/anthropometry/data/`` whose ``#`` header names the source, DOI, where
the numbers were found, the units (fractions of total body mass, of segment length, of stature) and the known
flags. :func:`load_table` reads one of them, or a user CSV of the same form, and validates it.
:func:`sagittal_segment_set` turns tables into the HAT / thigh / shank / foot fractions the sagittal model is
scaled with (docs/FORMATS.md §Defaults: Plagenhoef masses and limb COMs, Winter HAT COM, Winter radii of
gyration as a stand-in for the unavailable Erdmann table, Winter / Drillis & Contini lengths), each number
with its source and the set with the notes every report shows.

References
----------
Plagenhoef, S., Evans, F. G., & Abdelnour, T. (1983). Anatomical data for analyzing human motion. Research
Quarterly for Exercise and Sport, 54(2), 169-178.
Winter, D. A. (2009). Biomechanics and Motor Control of Human Movement (4th ed.), ch. 4. Wiley.
doi:10.1002/9780470549148.ch4
de Leva, P. (1996). Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters. J. Biomech. 29(9),
1223-1230. doi:10.1016/0021-9290(95)00178-6
"""

from mocap_id.anthropometry.segments import (
    DEFAULT_HEEL_FRACTION,
    MASS_SUM_TOLERANCE,
    MODEL_SEGMENTS,
    PRESETS,
    SagittalSegmentSet,
    SegmentParameters,
    sagittal_segment_set,
)
from mocap_id.anthropometry.tables import (
    OPTIONAL_NUMERIC_COLUMNS,
    REQUIRED_COLUMNS,
    SEXES,
    SHIPPED_TABLES,
    SegmentRow,
    SegmentTable,
    load_table,
    shipped_tables,
)

__all__ = [
    "DEFAULT_HEEL_FRACTION",
    "MASS_SUM_TOLERANCE",
    "MODEL_SEGMENTS",
    "OPTIONAL_NUMERIC_COLUMNS",
    "PRESETS",
    "REQUIRED_COLUMNS",
    "SEXES",
    "SHIPPED_TABLES",
    "SagittalSegmentSet",
    "SegmentParameters",
    "SegmentRow",
    "SegmentTable",
    "load_table",
    "sagittal_segment_set",
    "shipped_tables",
]
