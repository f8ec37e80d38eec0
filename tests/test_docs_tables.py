"""The tables of job results in README.md and docs/*.md are what docs/tables.py renders
from the recorded runs in docs/runs/ (issue 26, item 6: numbers come from runs, not hands)."""
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "tables.py"


def _tables():
    spec = importlib.util.spec_from_file_location("docs_tables", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


T = _tables()


def _marked():
    out = []
    for doc in T.DOCUMENTS:
        for m in T.MARK.finditer((ROOT / doc).read_text()):
            out.append((doc, m["name"]))
    return out


@pytest.mark.parametrize("doc,name", _marked())
def test_marked_table_equals_its_rendering(doc, name):
    text = (ROOT / doc).read_text()
    body = next(m["body"] for m in T.MARK.finditer(text) if m["name"] == name)
    assert body == T._links(doc, T.render(name)), \
        f"{doc}: table '{name}' differs from docs/tables.py's rendering; run python docs/tables.py --write"


def test_every_registered_table_is_in_a_document():
    assert {n for _, n in _marked()} == set(T.TABLES)


def test_check_passes_on_the_committed_documents():
    r = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def _edit_one_number(text, name):
    """The text with the first number of table `name`'s first data row changed."""
    m = next(m for m in T.MARK.finditer(text) if m["name"] == name)
    body = m["body"]
    rows = [line for line in body.splitlines() if line.startswith("|")]
    row = rows[2]                                   # header, rule, first data row
    num = re.search(r"\d+\.\d+", row)
    assert num, row
    changed = row[:num.start()] + str(float(num.group()) + 1) + row[num.end():]
    return text.replace(body, body.replace(row, changed, 1), 1)


def test_an_edited_number_in_a_copy_of_the_readme_fails_the_check(tmp_path):
    copy = tmp_path / "README.md"
    text = (ROOT / "README.md").read_text()
    copy.write_text(text)
    ok = subprocess.run([sys.executable, str(SCRIPT), "--check", str(copy)], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    copy.write_text(_edit_one_number(text, "claims-summary"))
    bad = subprocess.run([sys.executable, str(SCRIPT), "--check", str(copy)], capture_output=True, text=True)
    assert bad.returncode == 1
    assert "claims-summary" in bad.stdout


@pytest.mark.parametrize("name", sorted(T.RUNS))
def test_every_recorded_run_states_its_command_date_and_commit(name):
    meta = json.loads((ROOT / "docs" / "runs" / name / "run.json").read_text())
    assert meta["command"] == T.command_line(name)
    assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d", meta["date_utc"])
    assert re.fullmatch(r"[0-9a-f]{40}", meta["pilotbdft_commit"])
    kept = sorted(p.name for p in (ROOT / "docs" / "runs" / name).iterdir())
    assert kept == sorted(meta["files"] + ["run.json"])


def test_number_format_is_a_fixed_rule():
    assert [T.num(x) for x in (0.0131567, 2.3218, 138.04, 1.5, 120000.0, 3e-5, 0)] == \
        ["0.01316", "2.322", "138.0", "1.500", "1.200e5", "3.000e-5", "0"]
    assert T.num(None) == T.num(float("nan")) == "not evaluated"
    assert T.ratio_pct(0.7) == "-30.00 %"
