"""Shared fixtures: paths to the read-only Acronym sample, small meshes built in tmp_path, and a
local Dask cluster for the pipeline tests."""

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


@pytest.fixture(scope="module")
def client():
    """A client of a local cluster of 2 spawned one-thread workers (acbins' own engine), one
    per test module that asks for it."""
    from distributed import Client

    from acbins.pipeline import engine

    with engine.local_cluster(2) as cluster, Client(cluster) as c:
        yield c
