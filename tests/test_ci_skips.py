"""CI fails when a test expected to run is skipped (tests/conftest.py, PILOTBDFT_CI=1 from
.ci/run): a pytest run over a small suite of its own, with and without the variable."""
import os
import re
import subprocess
import sys
from pathlib import Path

import conftest

HERE = Path(__file__).resolve().parent
SUITE = {
    "test_sample.py": '''
import pytest

def test_runs():
    pass

def test_needs_a_missing_extra():
    pytest.skip("could not import 'not_installed_anywhere'")

@pytest.mark.skipif(True, reason="Graphviz 'dot' not installed")
def test_renders():
    pass

@pytest.mark.xfail(reason="a known failure, not a skip")
def test_known():
    assert False
''',
    "test_module_skip.py": '''
import pytest
pytest.importorskip("not_installed_anywhere_either")

def test_never_collected():
    pass
''',
}


def _run(tmp_path, ci: bool):
    for name, text in SUITE.items():
        (tmp_path / name).write_text(text)
    env = {k: v for k, v in os.environ.items() if k != conftest.CI_ENV}
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")])
    if ci:
        env[conftest.CI_ENV] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "conftest", "-p", "no:cacheprovider",
                           "-q", "-rfs", "--rootdir", str(tmp_path), str(tmp_path)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


def test_outside_ci_skips_stay_skips(tmp_path):
    run = _run(tmp_path, ci=False)
    assert run.returncode == 0, run.stdout
    assert re.search(r"1 passed, 3 skipped, 1 xfailed", run.stdout), run.stdout


def test_in_ci_an_unexpected_skip_fails_and_an_allowed_one_does_not(tmp_path):
    run = _run(tmp_path, ci=True)
    out = run.stdout
    assert run.returncode == 1, out
    assert "FAILED test_sample.py::test_needs_a_missing_extra" in out
    assert "not_installed_anywhere" in out and "expected to run" in out
    assert re.search(r"SKIPPED \[1\] test_sample.py:\d+: Graphviz 'dot' not installed", out)
    assert re.search(r"1 failed, 1 passed, 2 skipped, 1 xfailed", out), out   # dot + module
    section = out.split("that are expected to run")[1]
    assert "test_module_skip.py" in section and "not_installed_anywhere_either" in section


def test_every_allowed_skip_names_a_skip_of_this_suite():
    """The allow-list holds only skips that exist here, each with its reason."""
    sources = "\n".join(p.read_text() for p in HERE.glob("test_*.py") if p.name != Path(__file__).name)
    for pattern, why in conftest.ALLOWED_SKIPS.items():
        assert re.search(pattern, sources), pattern
        assert len(why.split()) >= 8, pattern


def test_ci_entry_point_sets_the_variable_and_runs_the_readme_command():
    run = (HERE.parent / ".ci" / "run").read_text()
    assert f"export {conftest.CI_ENV}=1" in run
    assert 'pip install ".[test]" && python -m pytest' in run
    readme = (HERE.parent / "README.md").read_text()
    assert 'pip install ".[test]" && python -m pytest' in readme
