"""`--help` of every command states each default once (issue 29: "(default 0) (default:
0)"), and the main job's --kp and --alpha say what is used without them."""
from __future__ import annotations

import argparse
import re

import pytest

from pilotbdft.cli import build_parser


def _commands():
    """Every command and sub-command ("model export") -> its parser."""
    found, todo = {}, [("", build_parser())]
    while todo:
        prefix, parser = todo.pop()
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sp in action.choices.items():
                    found[f"{prefix}{name}"] = sp
                    todo.append((f"{prefix}{name} ", sp))
    return found


def _option_blocks(text):
    """Option -> its help text (continuation lines joined) from a help screen."""
    blocks, current = {}, None
    for line in text.split("options:", 1)[-1].splitlines():
        if line.startswith("  -"):
            parts = re.split(r"\s{2,}", line.strip(), maxsplit=1)
            current = parts[0].split()[0].rstrip(",")
            blocks[current] = parts[1] if len(parts) > 1 else ""
        elif current and line.startswith(" " * 6):
            blocks[current] += " " + line.strip()
    return blocks


# "(default 0.5)", "(default: 0)", "default: the bundled pilot"; not the reading "default;..."
DEFAULT = re.compile(r"\bdefault(?=[: ])", re.I)


@pytest.mark.parametrize("name", sorted(_commands()))
def test_each_default_is_stated_once(name):
    blocks = _option_blocks(_commands()[name].format_help())
    assert blocks, name
    for option, text in blocks.items():
        assert len(DEFAULT.findall(text)) <= 1, f"{name} {option}: {text}"


def test_a_repeat_is_caught():
    text = "options:\n  --kv KV      gain (default 0) (default:\n               0)\n"
    assert len(DEFAULT.findall(_option_blocks(text)["--kv"])) == 2


def test_bdft_kp_and_alpha_state_their_defaults():
    blocks = _option_blocks(_commands()["bdft"].format_help())
    for option in ("--kp", "--alpha", "--kv", "--freqs", "--out"):
        assert "default" in blocks[option], (option, blocks[option])
    assert "kp=0.5, alpha=1" in blocks["--kp"] and "kp=1.25, alpha=5" in blocks["--kp"]


def test_the_a0_default_in_help_is_the_jobs_default():
    """The help of --a0 writes the fixed activation out (the parser imports no job); each
    such number is `jobs.activations.DEFAULT_A0`."""
    from pilotbdft.jobs.activations import DEFAULT_A0
    stated = {}
    for name, parser in _commands().items():
        found = re.search(r"\bdefault:? (\d+(?:\.\d+)?)", _option_blocks(parser.format_help())
                          .get("--a0", ""))
        if found:
            stated[name] = float(found.group(1))
    assert {"fit", "model export", "sensitivity", "simulate"} <= set(stated), stated
    assert all(v == DEFAULT_A0 for v in stated.values()), stated
