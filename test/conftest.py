"""Shared pytest fixtures."""

import os
from pathlib import Path

import pytest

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
