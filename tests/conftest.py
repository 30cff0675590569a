"""Shared fixtures.  ``shared/`` (the design docs and data sets) sits beside the repo."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pytest

from tests.ci_strict import MAY_SKIP_IN_CI

# Ultralytics must not reach for the network (fonts, weights, update checks) in tests
os.environ.setdefault("YOLO_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

# torchvision's model zoo loads CUDA bindings that crash when imported *after* MuJoCo has
# made its EGL context (seen with torch 2.14.1 + MuJoCo 4.0.1 + Mesa); the other order is
# fine, so load them first when they are installed.
with contextlib.suppress(ImportError):
    import torchvision.models  # noqa: F401

REPO = Path(__file__).resolve().parents[1]

pytest_plugins = ["tests.ci_strict"]


def shared_dir() -> Path:
    return Path(os.environ.get("VIBRACK_SHARED", REPO.parent / "shared"))


@pytest.fixture(scope="session")
def york_urban_dir() -> Path:
    path = shared_dir() / "datasets" / "york_urban" / "train"
    if not path.is_dir():
        pytest.skip(
            f"York Urban data set not found at {path}, {MAY_SKIP_IN_CI} (set VIBRACK_SHARED)"
        )
    return path
