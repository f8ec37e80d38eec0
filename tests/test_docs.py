"""The Python examples in README.md and docs/ (tutorial, api, periodic) run as written (the blocks of one
document run in order, sharing their names, as a reader would run them)."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ("README.md", "docs/tutorial.md", "docs/api.md", "docs/periodic.md")


def _blocks(doc):
    return re.findall(r"```python\n(.*?)```", (ROOT / doc).read_text(), re.S)


@pytest.mark.parametrize("doc", DOCS)
def test_examples_run(doc):
    blocks = _blocks(doc)
    assert blocks, f"{doc} has no Python example"
    namespace = {"__name__": "__docs__"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"{doc} block {i}", "exec"), namespace)
