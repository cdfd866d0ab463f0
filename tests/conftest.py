"""Shared test fixtures. Paths to ../shared data skip cleanly when the folder is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
# A git worktree sits elsewhere than the main clone: SMSL_SHARED_DIR points at shared/ then.
SHARED = Path(os.environ.get("SMSL_SHARED_DIR", SHARED))

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def solo8():
    import robots

    return robots.load("solo8")


@pytest.fixture(autouse=True, scope="session")
def _model_cache(tmp_path_factory):
    """Compiled-model cache in a per-run folder: tests never depend on a user's cache."""
    os.environ["SMSL_CACHE_DIR"] = str(tmp_path_factory.mktemp("smsl-cache"))


def shared_path(relative: str) -> Path:
    """A file under ../shared, or skip the test with the reason."""
    path = SHARED / relative
    if not path.exists():
        pytest.skip(f"../shared/{relative} not present (a fresh clone has no ../shared)")
    return path
