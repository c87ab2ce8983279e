"""`darwind bench NAME`: benchmarks that print one JSON object per figure on stdout.

Each benchmark lives in ``darwind/bench/<name>.py`` and defines
``add_arguments(parser)`` and ``run(args) -> Iterable[dict]``; every dict yielded is one figure
(at least ``{"figure": ..., "value": ..., "unit": ...}``), printed as one JSON line with ``--json``
or as an aligned table without it.
"""

from __future__ import annotations

import argparse
import importlib
import json

BENCHMARKS = ("atom", "bus", "cpg", "gait", "loop", "physics", "stack", "vision")


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(f"darwind.bench.{args.bench}")
    for figure in module.run(args):
        if args.json:
            print(json.dumps(figure), flush=True)
        else:
            extra = {k: v for k, v in figure.items() if k not in ("figure", "value", "unit")}
            tail = f"  {extra}" if extra else ""
            print(f"{figure['figure']:<44} {figure['value']!s:>12} {figure.get('unit', '')}{tail}",
                  flush=True)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="run a benchmark and print its figures")
    benches = parser.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name in BENCHMARKS:
        module = importlib.import_module(f"darwind.bench.{name}")
        summary = " ".join(module.__doc__.split("\n\n")[0].split()) if module.__doc__ else name
        # argparse %-formats help text: a literal % (as in "CPU % of one core") must be doubled
        p = benches.add_parser(name, help=summary.replace("%", "%%"))
        p.add_argument("--json", action="store_true", help="one JSON object per figure")
        module.add_arguments(p)
        p.set_defaults(func=_run)
