"""Test-suite configuration.

* Property-based tests are derandomised, so a run is reproducible and CI cannot pass or fail
  by the luck of the draw.
* In CI (``PILOTBDFT_CI=1``, set by ``.ci/run``) a test expected to run must not skip: a
  skip whose reason is not in ``ALLOWED_SKIPS`` becomes a failure (a skipped test module
  fails the session at its end), so a missing extra or a lost data file cannot pass
  silently. Outside CI skips stay skips (``-rs`` prints each reason).
"""
import os
import re

import pytest
from hypothesis import settings

settings.register_profile("derandomized", derandomize=True, print_blob=True)
settings.load_profile("derandomized")

CI_ENV = "PILOTBDFT_CI"
# skip reason (regular expression) -> why that skip is legitimately optional in CI
ALLOWED_SKIPS = {
    r"Graphviz 'dot' not installed":
        "Graphviz is a system package, not a pip one; .ci/run installs it where apt-get "
        "works, and the DOT text the drawing renders is checked without it",
    r"needs /proc":
        "Linux-only process introspection (no process outlives its command, nothing leaks "
        "into the environment); other platforms have no /proc",
}
_UNEXPECTED = []


def _in_ci() -> bool:
    return os.environ.get(CI_ENV) == "1"


def _reason(report) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:   # (file, line, "Skipped: why")
        return str(longrepr[2]).removeprefix("Skipped: ")
    return str(longrepr)


def unexpected_skip(report) -> str | None:
    """The reason of a skip that CI must not accept (None: not a skip, an xfail, an allowed
    skip, or not in CI)."""
    if not (_in_ci() and report.skipped) or hasattr(report, "wasxfail"):
        return None
    reason = _reason(report)
    return None if any(re.search(p, reason) for p in ALLOWED_SKIPS) else reason


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    reason = unexpected_skip(report)
    if reason is not None:
        report.outcome = "failed"
        report.longrepr = (f"skipped in CI ({CI_ENV}=1), but this test is expected to run: "
                           f"{reason}\n(a skip that is legitimately optional goes into "
                           "ALLOWED_SKIPS of tests/conftest.py, with its reason)")


def pytest_collectreport(report):
    reason = unexpected_skip(report)
    if reason is not None:   # a whole module skipped (importorskip at its top)
        _UNEXPECTED.append(f"{report.nodeid}: {reason}")


def pytest_terminal_summary(terminalreporter):
    if _UNEXPECTED:
        terminalreporter.section(f"modules skipped in CI ({CI_ENV}=1) that are expected to run")
        for line in _UNEXPECTED:
            terminalreporter.line(line)


def pytest_sessionfinish(session, exitstatus):
    if _UNEXPECTED and exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
