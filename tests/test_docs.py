"""The Python examples in README.md and docs/ (tutorial, api, periodic) run as written (the blocks of one
document run in order, sharing their names, as a reader would run them), and every block
of the docs/ pages that prints a result also asserts it (README.md is checked for running
only)."""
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
    if doc != "README.md":
        for i, code in enumerate(blocks):
            assert "print(" not in code or "assert " in code, f"{doc} block {i} prints but asserts nothing"
    namespace = {"__name__": "__docs__"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"{doc} block {i}", "exec"), namespace)


# issue 28: docs are reference pages, not diaries; a page longer than this is split by topic
MAX_DOC_LINES = 300


def test_no_document_is_over_the_page_limit():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted((ROOT / "benchmarks").glob("*.md"))]
    long = {str(p.relative_to(ROOT)): n for p in pages if (n := len(p.read_text().splitlines())) > MAX_DOC_LINES}
    assert not long, f"documents over {MAX_DOC_LINES} lines: {long}"
