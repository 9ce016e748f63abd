"""The analysis defaults, written once: what the derivative methods, the plate assignment and the marker-gap
filling use when nothing else is said. ``mocap_id.io.settings`` builds its settings' defaults from these, and the
functions of this floor take them as their default arguments (docs/FORMATS.md §Defaults).

A module of plain constants, with no imports, so that reading settings loads no numerical library.
"""

#: Derivative methods: the paper's window average, zero-lag Butterworth, Savitzky–Golay.
DERIVATIVE_METHODS = ("window", "butterworth", "savgol")

#: Default options per derivative method: ``window_s`` the paper's 0.05 s window; ``cutoff_hz`` and ``order``
#: the Butterworth cut-off and order per pass; ``savgol_window_s`` and ``savgol_order`` the Savitzky–Golay window
#: and polynomial order. ``uniform_rtol`` is the largest allowed deviation of a time step from the median step,
#: relative to it, for the methods that assume uniform sampling: 5 % accepts time stamps printed with 4 decimals
#: (TRC/MOT files) up to 200 Hz (at 120 Hz: 1.2 %; 5 decimals: 0.12 %) and refuses any dropped frame (100 %).
DERIVATIVE_DEFAULTS = {
    "window": {"window_s": 0.05},
    "butterworth": {"cutoff_hz": 6.0, "order": 2, "uniform_rtol": 0.05},
    "savgol": {"savgol_window_s": 0.1, "savgol_order": 3, "uniform_rtol": 0.05},
}

#: The value of ``window_s`` / ``cutoff_hz`` in the analysis settings that asks for a value fitted to the trial
#: (Winter's residual analysis, :mod:`mocap_id.kinematics.residual_analysis`); the analysis default. The numbers
#: above stay the defaults of the functions of this floor.
FITTED = "fitted"

#: Defaults of the force-plate assignment to feet.
PLATE_DEFAULTS = {
    "threshold_N": 20.0,  # vertical load below which a plate is unloaded (no COP)
    "min_duration_s": 0.05,  # shortest contact; real stance lasts > 0.2 s even in running
    "min_gap_s": 0.02,  # dips shorter than this inside a contact are bridged
    "tolerance_m": 0.15,  # COP to sole segment
    "still_speed_m_s": 0.5,  # a stance foot's heel or toe moves slower; a swing foot's both faster
    "shared_min_s": 0.02,  # evidence of two feet on one plate must last this long
    "cop_threshold_N": 20.0,  # a filtered marker-rate load below this is given at the origin, not at a COP
}

#: The plate threshold fitted to each plate's unloaded noise (``threshold_N = "fitted"``, the analysis default;
#: :func:`mocap_id.kinematics.plates.noise_threshold`): threshold = baseline + ``k`` robust standard deviations of
#: the vertical force over the plate's clearly unloaded samples, clipped to [``floor_N``, ``ceiling_N``].
#: ``k`` = 5: a Gaussian noise sample exceeds 5 sigma with probability 3e-7, under one sample per minute at 10 kHz,
#: and an isolated one is dropped by ``min_duration_s`` anyway. ``floor_N`` = 2 N: a noise-free (simulated) plate
#: still needs a level, and the centre of pressure of a smaller load is meaningless. ``ceiling_N`` = 50 N: a plate
#: noisier than 10 N is faulty, and is warned about. Clearly unloaded: farther than ``margin_s`` from any sample
#: above ``ceiling_N`` (loading ramps are shorter), at least ``min_unloaded_s`` of them, else ``threshold_N``.
PLATE_NOISE_DEFAULTS = {"k": 5.0, "floor_N": 2.0, "ceiling_N": 50.0, "margin_s": 0.05, "min_unloaded_s": 0.05}

#: Longest marker gap (frames) that is interpolated; a longer one is refused with its frame range.
MAX_GAP_FRAMES = 10
