"""Shared fixtures: the data folder beside the repository (skipped cleanly when absent), the default models and
the gait fitted to the sample data (built once per session: several modules use them and none changes them)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` beside the repository root; tests using it skip where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"reference data folder {SHARED_DATA} is absent (it sits beside the repository in CI)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def raj(shared_data) -> Path:
    """The OpenSim-format Rajagopal (2016) walking and running data in ``../shared/data``; skipped where absent."""
    d = shared_data / "opensim-rajagopal"
    if not d.is_dir():
        pytest.skip(f"{d} is absent")
    return d


@pytest.fixture(scope="session")
def opensim_ref(raj, tmp_path_factory):
    """OpenSim's own Scale → IK → ID per trial (:func:`tests._opensim_ref.run_pipeline`), run at most once per trial
    per test session and shared by every module that compares with it: ``opensim_ref("walk")`` → the paths
    ``ik``, ``model``, ``id``. Skipped where the ``opensim`` wheel is absent."""
    from tests._opensim_ref import run_pipeline

    cache: dict[str, dict[str, Path]] = {}

    def get(which: str) -> dict[str, Path]:
        if which not in cache:
            cache[which] = run_pipeline(raj, tmp_path_factory.mktemp(f"opensim_{which}") / "pipe", which)
        return cache[which]

    return get


@pytest.fixture(scope="session")
def models():
    """The default human–prosthesis models (:func:`mocap_id.load_models` with no arguments)."""
    from mocap_id import load_models

    return load_models()


@pytest.fixture(scope="session")
def fitted_gait(models):
    """The gait fitted to the sample data (:func:`mocap_id.app.sample_gait.fit_sample_gait`)."""
    from mocap_id.app.sample_gait import fit_sample_gait

    return fit_sample_gait(models.full).gait


@pytest.fixture(scope="session")
def optimized_gait(models):
    """The shipped optimized gait (``gait_optimized.toml``), else the gait fitted to the sample data."""
    from mocap_id import sample

    p = sample.path("gait_optimized.toml")
    if p.is_file():
        from mocap_id.io.gait_file import read_gait

        return read_gait(p)
    from mocap_id.app.sample_gait import fit_sample_gait

    return fit_sample_gait(models.full).gait


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", default=False,
                     help="also run the tests marked slow (100-step simulations, the 40-trial batch); CI does")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow (the README's test command and CI do)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
