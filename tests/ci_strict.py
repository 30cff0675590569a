"""A pytest plugin: under CI nothing may be missing.

With ``CI`` set (any value but empty, 0, false, no), a test or a test module that
would be skipped (``pytest.skip``, ``skipif``, ``importorskip``: no broker, no
PostgreSQL, no browser, no linter, a missing extra) fails instead, its reason kept.
The one exception is data kept outside the repository (``shared/``), which a clean clone
on another machine may not have: such a skip's reason says ``outside the repository``.
Elsewhere (a developer's laptop without Mosquitto) skips stay skips.
"""

from __future__ import annotations

import os

import pytest

#: the one skip CI allows (see the module text)
MAY_SKIP_IN_CI = "outside the repository"


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def _skip_reason(longrepr) -> str:
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2])
    return str(longrepr)


def _fail_skip_in_ci(report) -> None:
    if not report.skipped or hasattr(report, "wasxfail") or not in_ci():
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
