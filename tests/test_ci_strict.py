"""The CI rule itself (tests/ci_strict.py): under CI a skip is a failure, elsewhere a skip."""

import pytest

pytest_plugins = ["pytester"]

SKIPPING = """
import pytest

pytest.importorskip("no_such_package_anywhere")


def test_never_runs():
    pass
"""

SKIPS_INSIDE = """
import pytest


@pytest.mark.skipif(True, reason="no MQTT broker on 127.0.0.1:1883")
def test_broker():
    pass


def test_shared_data():
    pytest.skip("York Urban not found, outside the repository")


def test_runs():
    pass
"""


@pytest.mark.parametrize("ci", ["", "true", "1", "false"])
def test_a_skip_fails_only_under_ci(pytester, monkeypatch, ci):
    monkeypatch.setenv("CI", ci)
    strict = ci in ("true", "1")
    pytester.makepyfile(test_skips_inside=SKIPS_INSIDE)
    outcomes = pytester.runpytest("-p", "tests.ci_strict", "-p", "no:warnings").parseoutcomes()
    if strict:  # the broker's skip errors (at set-up); data outside the repository may skip
        assert outcomes == {"errors": 1, "skipped": 1, "passed": 1}, outcomes
    else:
        assert outcomes == {"skipped": 2, "passed": 1}, outcomes
    pytester.makepyfile(test_module_skip=SKIPPING)
    result = pytester.runpytest("-p", "tests.ci_strict", "-p", "no:warnings", "test_module_skip.py")
    if strict:  # a module that cannot import its extra is an error, and the run fails
        assert result.ret != 0 and result.parseoutcomes().get("errors") == 1
        result.stdout.fnmatch_lines(["*CI is set and nothing may be missing*"])
    else:
        assert result.ret == 5 or result.parseoutcomes() == {"skipped": 1}
