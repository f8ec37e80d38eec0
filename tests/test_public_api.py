"""The public API is `pilotbdft.__all__`: at most 60 names, each documented in numpydoc
form (Parameters naming every argument of its signature, Returns, Examples), as
python-control's docstring test does. A new argument without its documentation fails."""
import inspect
import re

import pytest

import pilotbdft

MAX_NAMES = 60


def _sections(doc: str) -> dict:
    """numpydoc sections of a docstring: {title: body lines}."""
    lines = inspect.cleandoc(doc or "").splitlines()
    out, title = {}, None
    for i, line in enumerate(lines):
        if i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip()) and line.strip():
            title = line.strip()
            out[title] = []
        elif title and not re.fullmatch(r"-{3,}", line.strip()):
            out[title].append(line)
    return out


def _documented(body) -> set:
    """Parameter names of a Parameters section: unindented 'name : type' or 'a, b : type'."""
    names = set()
    for line in body:
        if line and not line.startswith(" "):
            head = line.split(":")[0]
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _parameters(obj):
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        return []
    return [p for p in sig.parameters if p not in ("self", "cls")]


def test_the_public_api_is_small():
    assert len(pilotbdft.__all__) <= MAX_NAMES, len(pilotbdft.__all__)


@pytest.mark.parametrize("name", [n for n in pilotbdft.__all__ if n != "__version__"])
def test_public_name_is_fully_documented(name):
    obj = getattr(pilotbdft, name)
    if not (inspect.isfunction(obj) or inspect.isclass(obj)):
        return
    doc = obj.__doc__ or ""
    sec = _sections(doc)
    params = _parameters(obj)
    if params:
        assert "Parameters" in sec, f"{name}: no Parameters section"
        missing = [p for p in params if p not in _documented(sec["Parameters"])]
        assert not missing, f"{name}: undocumented parameters {missing}"
    if inspect.isfunction(obj):
        assert "Returns" in sec or "Yields" in sec, f"{name}: no Returns section"
    assert "Examples" in sec and any(">>>" in line for line in sec["Examples"]), \
        f"{name}: no runnable Examples section"
