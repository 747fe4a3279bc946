"""Shared fixtures: paths to the read-only Acronym sample and small meshes built in tmp_path."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ACRONYM_SAMPLE = ROOT.parent / "shared" / "fixtures" / "acronym"


@pytest.fixture(scope="session")
def acronym_sample() -> Path:
    """The real Acronym sample (one mug, FleX labels) in ../shared, read-only."""
    if not (ACRONYM_SAMPLE / "grasps").is_dir():
        pytest.skip(f"the Acronym sample is absent: expected it at {ACRONYM_SAMPLE}")
    return ACRONYM_SAMPLE


@pytest.fixture(scope="session")
def acronym_sample_file(acronym_sample: Path) -> Path:
    """The sample's one grasp file."""
    files = sorted((acronym_sample / "grasps").glob("*.h5"))
    assert files, f"no .h5 grasp file under {acronym_sample / 'grasps'}"
    return files[0]
