"""Every command a user can type answers `--help`: `darwind`, each subcommand, and each of their
own subcommands (`darwind bench NAME`, `darwind calibrate ...`), and the help names every one.

argparse formats help lazily, with %-formatting, so a help text carrying a bare % (a benchmark's
"CPU % of one core") builds fine and fails only when someone asks for help.
"""

from __future__ import annotations

import argparse
import contextlib
import io

import pytest

from darwind.cli import build_parser


def _subcommands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
                 ) -> list[tuple[str, ...]]:
    """Every path of subcommand names below parser, depth first."""
    paths = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                paths.append(prefix + (name,))
                paths += _subcommands(sub, prefix + (name,))
    return paths


COMMANDS = _subcommands(build_parser())


def _help(argv: list[str]) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as stop:
        build_parser().parse_args([*argv, "--help"])
    assert stop.value.code == 0, argv
    return out.getvalue()


def test_the_commands_are_found() -> None:
    tops = {path[0] for path in COMMANDS}
    assert {"run", "sim-bus", "bench", "calibrate", "experiment"} <= tops, tops
    assert ("bench", "vision") in COMMANDS


@pytest.mark.parametrize("path", [(), *COMMANDS], ids=lambda p: " ".join(p) or "darwind")
def test_every_command_answers_help(path: tuple[str, ...]) -> None:
    text = _help(list(path))
    assert text.startswith("usage: darwind"), text[:200]
    below = [p[len(path)] for p in COMMANDS if len(p) == len(path) + 1 and p[:len(path)] == path]
    for name in below:
        assert name in text, f"`darwind {' '.join(path)} --help` does not name {name}"
