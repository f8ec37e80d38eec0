"""Timings in the docs come from recorded benchmark runs, not from hands: each output block
of benchmarks/*.md marked `<!-- run: runs/NAME.txt -->` is that recorded output verbatim,
every recorded output is quoted, and every number the README's "Speed" section quotes
appears in one of the recorded outputs, as does its date."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
RUNS = BENCH / "runs"
BLOCK = re.compile(r"<!-- run: (?P<name>runs/[\w.-]+) -->\n```text\n(?P<body>.*?)```", re.S)
NUMBER = re.compile(r"(?<![\w.])(\d+\.\d+)(?= ?(?:s|min|x)\b)")


def _quoted():
    return [(page, m["name"], m["body"]) for page in sorted(BENCH.glob("*.md"))
            for m in BLOCK.finditer(page.read_text())]


def _records():
    return "\n".join(p.read_text() for p in sorted(RUNS.glob("*.txt")))


def test_each_quoted_output_is_its_recorded_run_verbatim():
    quoted = _quoted()
    assert quoted, "benchmarks/README.md quotes no recorded run"
    for page, name, body in quoted:
        assert (BENCH / name).is_file(), f"{page.name} quotes {name}, which is not recorded"
        assert body == (BENCH / name).read_text(), f"{page.name}: the block of {name} differs from the file"


def test_every_recorded_run_is_quoted():
    names = {name for _, name, _ in _quoted()}
    orphans = [p.name for p in RUNS.glob("*.txt") if f"runs/{p.name}" not in names]
    assert not orphans, f"recorded runs quoted nowhere: {orphans}"


def test_the_readme_speed_numbers_come_from_the_recorded_runs():
    readme = (ROOT / "README.md").read_text()
    speed = readme.split("## Speed", 1)[1].split("\n## ", 1)[0]
    numbers = NUMBER.findall(speed)
    assert len(numbers) >= 5, f"the Speed section quotes too few timings: {numbers}"
    records = _records()
    missing = [n for n in numbers if not re.search(rf"(?<![\d.]){re.escape(n)}", records)]
    assert not missing, f"README Speed numbers in no recorded run: {missing}"
    dates = re.findall(r"\d{4}-\d{2}-\d{2}", speed)
    assert dates and all(d in records for d in dates), f"README Speed dates {dates} in no recorded run"
