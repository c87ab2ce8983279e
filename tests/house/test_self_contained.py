"""The repository stands on its own: no file points outside it, and no text speaks of how the
project was made.

Every fact the code relies on is in docs/ with its source (datasheet, e-Manual page, ROBOTIS
framework file and function, paper section), so a reader never needs a document that is not
here. This reads every file of the checkout (git's tracked and not-ignored files; without git,
the tree) and fails on:

- a pointer outside the repository: a design file or fact sheet that is not part of it, a
  numbered section of one, a path up out of it;
- a Markdown file named anywhere that is not in the repository;
- words from how the project was made rather than from what it does: the paper called by a
  working name, numbered work items, unfinished merges (FORBIDDEN below has each pattern).

Matos & Santos (2014) is "the paper"; its sections, equations, figures and tables are cited by
number. A random seed is still a seed.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
THIS = Path(__file__).resolve().relative_to(REPO).as_posix()

# What is forbidden, and what to write instead.
FORBIDDEN: tuple[tuple[str, str], ...] = (
    (r"\.\./shared|\bshared/reference|\breference/[\w-]+\.md|\bDESIGN\.md\b",
     "points at a file outside the repository: put the fact in docs/ with its source and "
     "point there"),
    (r"\breference\s+§|\(§\s*\d",
     "cites a section of a fact sheet that is not in the repository: cite the source itself "
     "(datasheet, e-Manual page, framework file and function) or the docs/ page that holds it"),
    (r"\bseed\s+paper\b|\bseed(?:'s)?\s+(?:tables?|fig(?:ure)?s?\b|figs?\.|eqs?\.|equations?|"
     r"sections?|§|printed|prints|offsets|warning|warns|describes|found|developmental)\b|"
     r"\bthe\s+seed\s+\((?:fig|eq|table|section|\d)|\(seed:\s*\d",
     "calls the paper \"the seed\": it is \"the paper\" (Matos & Santos 2014)"),
    (r"(?<![A-Za-z])issue[ _]\d|\bissue's\b|\bthe\s+issue\s+(?:spells|asks|says|wants|requires)",
     "speaks of a work item: say what the code or the test does instead"),
    (r"\bhas\s+not\s+landed\b|\broom\s+has\s+not\b",
     "speaks of how the project was assembled: say what the product does"),
)
PATTERNS = tuple((re.compile(rx, re.IGNORECASE), why) for rx, why in FORBIDDEN)

MARKDOWN_NAME = re.compile(r"(?<![\w/.:-])([\w.-][\w./-]*\.md)\b")
# Markdown names that are not meant to exist, each with where and why.
NOT_FILES = {
    "missing.md": "tests/daemon_control/test_daemon_control_docs.py: the file a check is "
                  "pointed at that does not exist, on purpose",
}
SKIP_DIRS = {".git", ".venv", "venv", "__pycache__", "build", "dist", ".pytest_cache",
             ".hypothesis", ".mypy_cache", ".ruff_cache"}


def repository_files() -> list[str]:
    """The checkout's files, relative to REPO: git's tracked and not-ignored ones, or, where the
    tree is a plain copy without git (the i386 CI root), every file outside SKIP_DIRS."""
    try:
        out = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z", "--cached", "--others",
                              "--exclude-standard"], capture_output=True, check=True, timeout=60)
        return [p for p in out.stdout.decode().split("\0") if p and (REPO / p).is_file()]
    except (OSError, subprocess.CalledProcessError):
        files = []
        for root, dirs, names in os.walk(REPO):
            dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.endswith(".egg-info")]
            files += [os.path.relpath(os.path.join(root, n), REPO) for n in names]
        return files


def text_of(path: str) -> str | None:
    """The file as text, or None for a binary file (images, captures, arrays)."""
    data = (REPO / path).read_bytes()
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def _in_repository(path: Path) -> bool:
    """A file inside the checkout (a path up and out of it, to a file that exists, is not)."""
    resolved = path.resolve()
    return resolved.is_file() and resolved.is_relative_to(REPO)


@pytest.fixture(scope="module")
def texts() -> dict[str, str]:
    out = {}
    for path in repository_files():
        if Path(path).as_posix() == THIS:
            continue   # this file spells the patterns out
        text = text_of(path)
        if text is not None:
            out[Path(path).as_posix()] = text
    assert len(out) > 100, f"found only {len(out)} text files under {REPO}"
    return out


def test_no_file_points_outside_the_repository_or_speaks_of_how_it_was_made(
        texts: dict[str, str]) -> None:
    found = []
    for path, text in sorted(texts.items()):
        for number, line in enumerate(text.splitlines(), 1):
            for pattern, why in PATTERNS:
                match = pattern.search(line)
                if match:
                    found.append(f"{path}:{number}: {match.group(0)!r} {why}\n    {line.strip()}")
    assert not found, "\n".join(found)


def test_every_markdown_file_named_is_in_the_repository(texts: dict[str, str]) -> None:
    names = {Path(p).name for p in texts}
    missing = []
    for path, text in sorted(texts.items()):
        here = (REPO / path).parent
        for number, line in enumerate(text.splitlines(), 1):
            for name in MARKDOWN_NAME.findall(line):
                if name in NOT_FILES or "://" in line and f"/{name}" in line:
                    continue
                if "/" in name:
                    found = any(_in_repository(base / name) for base in (REPO, here))
                else:
                    found = name in names
                if not found:
                    missing.append(f"{path}:{number}: {name} is not in the repository\n"
                                   f"    {line.strip()}")
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize("line", [
    "Equations (DESIGN.md, \"The CPG\")",
    "IMU (reference §5): 10-bit words",
    "see shared/reference/darwin-op-hardware.md §4",
    "a parameter set of the seed paper",
    "Load a gait preset (the seed's Tables 1-3).",
    "the seed prints phi_i - phi_o",
    "The seed (Fig. 18/19, 5.3) found",
    "\"A_compass at the horizon (seed: 12)\"",
    '"""A fall while walking (issue 4 item 5): the walk stops',
    "ISSUE_7_METHODS = {...}",
    "LATENESS_P99_US = 300.0  # the daemon issue's target",
    "continue  # that room has not landed in this checkout",
])
def test_the_patterns_catch_what_they_are_for(line: str) -> None:
    assert [why for pattern, why in PATTERNS if pattern.search(line)], line


@pytest.mark.parametrize("line", [
    "bias drawn once from the seed and fresh Gaussian noise per read",
    "rng = np.random.default_rng(seed)",
    "def readings(seed: int) -> list:",
    "PhysicsBody(seed=seed)",
    "the impulse, its bearing and its moment drawn from the seed",
    "\"\"\"The seed's push: (impulse N s, bearing deg off the heading, moment s).\"\"\"",
    "Matos & Santos (2014), section 5.4; the paper's Fig. 17",
    "a support-foot switch needs hysteresis (HULKs/hulk#411)",
    "wait for room only while bytes wait",
    "the ROBOTIS e-Manual, Dynamixel Protocol 1.0 page",
])
def test_the_patterns_leave_ordinary_words_alone(line: str) -> None:
    assert not [why for pattern, why in PATTERNS if pattern.search(line)], line
