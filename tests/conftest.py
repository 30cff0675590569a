"""Shared fixtures.  ``shared/`` (the design docs and data sets) sits beside the repo."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pytest

# Ultralytics must not reach for the network (fonts, weights, update checks) in tests
os.environ.setdefault("YOLO_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

# torchvision's model zoo loads CUDA bindings that crash when imported *after* MuJoCo has
# made its EGL context (seen with torch 2.14.1 + MuJoCo 4.0.1 + Mesa); the other order is
# fine, so load them first when they are installed.
with contextlib.suppress(ImportError):
    import torchvision.models  # noqa: F401

REPO = Path(__file__).resolve().parents[1]

#: under CI a missing broker, database, browser, linter or extra is a failure, not a skip
IN_CI = os.environ.get("CI", "").lower() not in ("", "0", "false", "no")
#: the one skip CI allows: data sets kept outside the repository (``shared/``), which a
#: clean clone on another machine may not have beside it
MAY_SKIP_IN_CI = "outside the repository"


def _skip_reason(longrepr) -> str:
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2])
    return str(longrepr)


def _fail_skip_in_ci(report) -> None:
    if not IN_CI or not report.skipped or hasattr(report, "wasxfail"):
        return
    reason = _skip_reason(report.longrepr)
    if MAY_SKIP_IN_CI in reason:
        return
    report.outcome = "failed"
    report.longrepr = f"skipped, but CI is set and nothing may be missing there: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_skip_in_ci(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_skip_in_ci(outcome.get_result())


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
