"""What a refused command printed on stderr, for the tests of one-line refusals."""
from __future__ import annotations

import re

# The native compiler's notes: the first test on a worker with an empty cache compiles the
# model's code, and says so on stderr.
COMPILE_NOTE = re.compile(r"pilotbdft: (compiling|still compiling|compiled) \S+\.so\b")


def error_line(err: str, *needles: str, progress: bool = False) -> str:
    """The one line of the stderr text `err`, besides the compiler's notes (and the
    progress lines when `progress`), checked to be a pilotbdft error holding every needle."""
    lines = [x for x in err.strip().splitlines() if not COMPILE_NOTE.match(x)
             and not (progress and x.startswith("pilotbdft: progress:"))]
    assert len(lines) == 1, lines
    assert lines[0].startswith("pilotbdft: error: "), lines
    for needle in needles:
        assert needle in lines[0], lines
    return lines[0]
