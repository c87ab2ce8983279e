"""`darwinctl`: command a running darwind through its socket, one subcommand per method.

The subcommands are generated from the method table (``methods.py``), so they cannot drift from
what the daemon serves: a method's required params become positional arguments, its optional
params ``--options``, and ``darwinctl call METHOD '{json}'`` reaches any method by name. Output is
for people by default and JSON with ``--json``.

Exit codes: 0 done; 1 the daemon answered with an error (or not in time); 2 usage;
3 darwind is not running; 4 not permitted to use its socket.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any, Callable, Mapping, Sequence, TextIO

from darwind.control.client import (EXIT_ERROR, EXIT_FORBIDDEN, EXIT_NOT_RUNNING, Client,
                                    ClientError)
from darwind.control.jsonrpc import Method, Param, RpcError, allowed
from darwind.control.methods import (CLIENT_TABLES, COMMANDS, EXTENSIBLE, TELEMETRY_MAX_RATE,
                                     WATCH_FIELDS, method_table)
from darwind.control.server import socket_path

EXIT_USAGE = 2

# darwinctl's exit codes and its client, as importers of darwind.control.ctl know them
__all__ = ["EXIT_ERROR", "EXIT_FORBIDDEN", "EXIT_NOT_RUNNING", "EXIT_USAGE", "Client",
           "ClientError", "build_parser", "main", "render", "watch_line"]


def _flatten(value: Any, prefix: str = "") -> list[tuple[str, str]]:
    """A result as (key, text) rows; nested objects become dotted keys."""
    if isinstance(value, dict):
        rows: list[tuple[str, str]] = []
        for key, item in value.items():
            rows += _flatten(item, f"{prefix}{key}" if not prefix else f"{prefix}.{key}")
        return rows
    return [(prefix, _text(value))]


def _text(value: Any) -> str:
    """One value for people: yes/no, comma lists, '-' for nothing."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return ", ".join(_text(v) for v in value) or "none"
    if isinstance(value, dict):
        return " ".join(f"{k}={_text(v)}" for k, v in value.items())
    return str(value)


def render(result: Any) -> str:
    """A method's result for people: aligned key/value lines, or 'ok'."""
    if result is None:
        return "ok"
    if isinstance(result, dict):
        rows = _flatten(result)
        if not rows:
            return "ok"
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
    return _text(result)


def _number(value: Any, fmt: str, scale: float = 1.0) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "-"
    return format(value * scale, fmt)


def _pair(value: Any, fmt: str) -> str:
    """A [left, right] field as 'L x R y'."""
    left, right = value if isinstance(value, list) and len(value) == 2 else (None, None)
    return f"L {_number(left, fmt)} R {_number(right, fmt)}"


def watch_line(record: Mapping[str, Any]) -> str:
    """The live one-line status `darwinctl watch` shows for one telemetry record."""
    r = record
    engine = r.get("engine")
    return (f"mode {r.get('mode') or '-'}" + (f" ({engine})" if engine else "") +
            f" | phase {_pair(r.get('phase'), '+.2f')}"
            f" | cmd compass {_number(r.get('compass'), '.1f')}"
            f" turn {_number(r.get('turn'), '+.1f')}"
            f" lateral {_number(r.get('lateral'), '+.3f')}"
            f" | load {_pair(r.get('load'), '.1f')} N"
            f" | late {_number(r.get('lateness_us'), '.2f', 1e-3)} ms"
            f" | faults {_text(r.get('faults'))}")


# -- commands ----------------------------------------------------------------------------------

def _on_off(text: str) -> bool:
    words = {"on": True, "off": False, "true": True, "false": False, "yes": True, "no": False,
             "1": True, "0": False}
    try:
        return words[text.lower()]
    except KeyError:
        raise argparse.ArgumentTypeError(f"{text!r} is not on or off") from None


def _words(text: str) -> list[str]:
    return [w for w in text.split(",") if w]


def _assignment(text: str) -> tuple[str, Any]:
    name, sep, raw = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=VALUE")
    try:
        return name, json.loads(raw)
    except ValueError:
        return name, raw  # a bare word is a string


CONVERT: dict[type, Callable[[str], Any]] = {float: float, int: int, bool: _on_off, str: str,
                                             list: _words}
METAVAR = {float: "X", int: "N", bool: "on|off", str: "NAME", list: "A,B"}


def _add_param(parser: argparse.ArgumentParser, param: Param) -> None:
    """A param as an argument: positional when required, --name otherwise."""
    help_text = f"{param.doc} ({allowed(param)})" if param.doc else allowed(param)
    kwargs: dict[str, Any] = {"type": CONVERT[param.type], "help": help_text,
                              "dest": f"param_{param.name}", "metavar": METAVAR[param.type]}
    if param.choices is not None and param.type is str:
        kwargs["choices"] = param.choices
        kwargs["metavar"] = "{" + ",".join(param.choices) + "}"
    if param.required:
        parser.add_argument(**kwargs)
    else:
        parser.add_argument(f"--{param.name}", default=argparse.SUPPRESS, **kwargs)


def _first_sentence(text: str) -> str:
    return text.split(". ")[0].rstrip(".")


def _global_options(parser: argparse.ArgumentParser, defaults: bool) -> None:
    """--socket, --json, --timeout; on subcommands too (without defaults, so the top ones hold)."""
    def default(value: Any) -> Any:
        return value if defaults else argparse.SUPPRESS
    parser.add_argument("--socket", metavar="PATH", default=default(None),
                        help="darwind's socket (default: $DARWIND_SOCKET or "
                        f"{socket_path(None, {})})")
    parser.add_argument("--json", action="store_true", default=default(False),
                        help="print JSON for scripts")
    parser.add_argument("--timeout", type=float, default=default(5.0), metavar="S",
                        help="seconds to wait for darwind (default 5)")


def _add_method_commands(sub: Any, methods: Sequence[Method], common: argparse.ArgumentParser
                         ) -> None:
    """One subcommand per method word: `walk` sets, `walk start` / `walk stop` act."""
    by_name = {m.name: m for m in methods}
    groups: dict[str, tuple[Method | None, dict[str, Method]]] = {}
    for name, words in COMMANDS.items():
        head, _, verb = words.partition(" ")
        main, verbs = groups.get(head, (None, {}))
        if verb:
            verbs[verb] = by_name[name]
        else:
            main = by_name[name]
        groups[head] = (main, verbs)
    for head, (main, verbs) in groups.items():
        doc = (main or next(iter(verbs.values()))).doc
        epilog = "\n".join(f"  {head} {verb}: {m.doc}" for verb, m in verbs.items()) or None
        p = sub.add_parser(head, help=_first_sentence(doc), parents=[common],
                           description=main.doc if main else None, epilog=epilog,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        if main is None:   # verbs alone (`motion play NAME`): each its own params
            _add_verb_commands(p, verbs, common)
            continue
        if verbs:
            p.add_argument("action", choices=list(verbs), nargs="?" if main else None,
                           help=" or ".join(verbs))
        if main is not None:
            for param in main.params:
                _add_param(p, param)
            if main.name in EXTENSIBLE:
                p.add_argument("--set", dest="extra", action="append", type=_assignment,
                               default=[], metavar="NAME=VALUE",
                               help=f"any other param by name, e.g. {EXTENSIBLE[main.name]} "
                               "(the daemon checks the name and the range)")
        p.set_defaults(func=_run_method, main=main, verbs=verbs)


def _add_verb_commands(parser: argparse.ArgumentParser, verbs: Mapping[str, Method],
                       common: argparse.ArgumentParser) -> None:
    """`HEAD VERB [params]`: one sub-subcommand per verb, its method's params as arguments."""
    sub = parser.add_subparsers(dest="verb", metavar="ACTION", required=True)
    for verb, method in verbs.items():
        p = sub.add_parser(verb, help=_first_sentence(method.doc), parents=[common],
                           description=method.doc)
        for param in method.params:
            _add_param(p, param)
        p.set_defaults(func=_run_method, main=method, verbs={})


def _params_of(args: argparse.Namespace, method: Method) -> dict[str, Any]:
    params = {p.name: getattr(args, f"param_{p.name}") for p in method.params
              if hasattr(args, f"param_{p.name}")}
    params.update(getattr(args, "extra", []))
    return params


def _output(args: argparse.Namespace, out: TextIO, result: Any, human: str | None = None) -> None:
    if args.json:
        print(json.dumps(result), file=out)
    else:
        print(human if human is not None else render(result), file=out)


def _run_method(args: argparse.Namespace, client: Client, out: TextIO) -> int:
    main: Method | None = args.main
    action = getattr(args, "action", None)
    if action is not None:
        if main is not None and _params_of(args, main):
            raise ClientError(f"give either `{action}` or parameters, not both", EXIT_USAGE)
        method, params = args.verbs[action], {}
    else:
        assert main is not None
        method, params = main, _params_of(args, main)
    result = client.call(method.name, params)
    human = None
    if method.name == "status":
        hello = client.hello
        human = (f"darwind {hello.get('version', '?')} (protocol {hello.get('protocol', '?')}) "
                 f"at {client.path}\n{render(result)}")
    _output(args, out, result, human)
    return 0


def _run_call(args: argparse.Namespace, client: Client, out: TextIO) -> int:
    result = client.call(args.method, args.params)
    _output(args, out, result)
    return 0


def _run_watch(args: argparse.Namespace, client: Client, out: TextIO) -> int:
    client.set_timeout(max(args.timeout, 5.0 / args.rate))
    sub = client.call("telemetry.subscribe", {"fields": list(WATCH_FIELDS), "rate": args.rate})
    live = out.isatty() and not args.json
    shown = 0
    try:
        for message in client.notifications():
            params = message.get("params", {})
            if (message.get("method") != "telemetry"
                    or params.get("subscription") != sub["subscription"]):
                continue
            record = params.get("record", {})
            if args.json:
                print(json.dumps(record), file=out, flush=True)
            elif live:
                out.write("\r" + watch_line(record) + "\x1b[K")
                out.flush()
            else:
                print(watch_line(record), file=out, flush=True)
            shown += 1
            if args.count and shown >= args.count:
                break
    except KeyboardInterrupt:
        pass
    if live:
        out.write("\n")
    return 0


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"params are not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("params must be a JSON object, e.g. '{\"compass\": 8}'")
    return value


def build_parser() -> argparse.ArgumentParser:
    """darwinctl's argument parser, its subcommands generated from the method table."""
    methods = method_table(CLIENT_TABLES)
    parser = argparse.ArgumentParser(prog="darwinctl", description=__doc__.splitlines()[0],
                                     epilog=__doc__.split("\n\n")[-1])
    _global_options(parser, defaults=True)
    common = argparse.ArgumentParser(add_help=False)
    _global_options(common, defaults=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_method_commands(sub, methods, common)
    p = sub.add_parser("watch", help="live status line from a telemetry subscription",
                       parents=[common])
    p.add_argument("--rate", type=float, default=5.0, metavar="HZ",
                   help=f"updates per second (0.1 to {TELEMETRY_MAX_RATE:g}, default 5)")
    p.add_argument("--count", type=int, default=0, metavar="N", help="stop after N updates")
    p.set_defaults(func=_run_watch)
    p = sub.add_parser("call", help="call any method by name with JSON params", parents=[common])
    p.add_argument("method")
    p.add_argument("params", nargs="?", type=_json_object, default={},
                   help="a JSON object, e.g. '{\"compass\": 8}'")
    p.set_defaults(func=_run_call)
    return parser


def main(argv: Sequence[str] | None = None, out: TextIO | None = None,
         err: TextIO | None = None) -> int:
    """Run darwinctl; returns the exit code."""
    out = out or sys.stdout
    err = err or sys.stderr
    args = build_parser().parse_args(argv)
    path = socket_path(args.socket, {k: v for k, v in os.environ.items()
                                     if k == "DARWIND_SOCKET"})
    try:
        with Client(path, args.timeout) as client:
            return args.func(args, client, out)
    except ClientError as exc:
        print(f"darwinctl: {exc}", file=err)
        return exc.exit_code
    except RpcError as exc:
        if args.json:
            print(json.dumps({"error": exc.to_dict()}), file=out)
        else:
            print(f"darwinctl: {exc.message}", file=err)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
