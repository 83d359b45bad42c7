"""Shared pytest fixtures."""

import os
from pathlib import Path

import pytest
from hypothesis import settings

# Property-based tests draw the same examples on every run (reproducible CI, like every
# other seeded generator in the suite); exploring new examples is a local choice:
# `pytest --hypothesis-profile=explore`.
settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def seaglider_data_dir() -> Path:
    """The shared real Seaglider dives: $GLIDER_ADCP_NAV_SEAGLIDER_DATA, by default
    ../shared/data/seaglider beside the repository. Fails (never skips) when absent, so
    a CI run without the data is red, not silently green."""
    path = Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               REPO_ROOT.parent / "shared" / "data" / "seaglider"))
    if not (path / "README.md").is_file():
        pytest.fail(f"real Seaglider data not found at {path}: set "
                    "GLIDER_ADCP_NAV_SEAGLIDER_DATA to the shared/data/seaglider folder")
    return path


@pytest.fixture
def ros(monkeypatch, tmp_path):
    """A private rclpy Context on a quiet random domain (test/rosutil.py), closed after."""
    from rosutil import RosTestContext

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
    ctx = RosTestContext()
    yield ctx
    ctx.close()


def pytest_configure(config):
    # `.ci/test` runs everything; a vehicle's `colcon test` can pick with -m.
    config.addinivalue_line("markers", "data: needs the shared real Seaglider dives "
                                       "($GLIDER_ADCP_NAV_SEAGLIDER_DATA)")
    config.addinivalue_line("markers", "slow: takes more than ~5 s on the CI machine")


def pytest_collection_modifyitems(config, items):
    """Every test that uses the real dives is a `data` test, marked or not."""
    for item in items:
        if "seaglider_data_dir" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.data)
