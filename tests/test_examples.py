"""Every Examples section in the package runs (doctest), so the documentation shows what
the code does today. The jobs' examples run whole jobs and carry the slow marker."""
import doctest
import importlib
import pkgutil

import pytest

import pilotbdft


def _modules(jobs: bool):
    names = []
    for info in pkgutil.walk_packages(pilotbdft.__path__, "pilotbdft."):
        if info.name.endswith("__main__"):
            continue
        if info.name.startswith(("pilotbdft.jobs", "pilotbdft.cli")) == jobs:
            names.append(info.name)
    return names


def _run(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                             verbose=False, report=True)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples fail in {name}"


@pytest.mark.parametrize("name", _modules(jobs=False))
def test_examples_run(name):
    _run(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", _modules(jobs=True))
def test_job_examples_run(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)   # a job's example writes into the working folder
    _run(name)
