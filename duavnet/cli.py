"""Command line: ``duavnet run | config show | study | report | replay | snapshot``.

Every user error (a :class:`~duavnet.errors.DuavnetError`) is printed as one
line ``duavnet: error: ...`` and exits with status 2; there is no traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

from duavnet.errors import DuavnetError

_TYPE_NAMES = {"int": "an integer", "float": "a number"}


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line ``duavnet: error: ...``, exit 2.

    Argparse's own message is reworded to the ``KEY: got VALUE, expected ...``
    form where it names a value, and misspelt subcommands or options get a
    "did you mean" hint.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # no prefixes of long options: a prefix that is unambiguous today would
        # silently bind to another option once one with the same prefix is added
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print one line and exit with status 2 (argparse's usage-error status)."""
        self.exit(2, f"duavnet: error: {self._reword(message)} (see {self.prog} --help)\n")

    def _reword(self, message: str) -> str:
        from duavnet.registry import suggest

        m = re.fullmatch(r"argument (\S+): invalid (\w+) value: (.*)", message)
        if m:
            name, typ, value = m.groups()
            return f"{name.split('/')[0]}: got {value}, expected {_TYPE_NAMES.get(typ, typ)}"
        m = re.fullmatch(r"argument (\S+): invalid choice: '([^']*)' \(choose from (.*)\)",
                         message)
        if m:
            name, value, choices = m.groups()
            names = re.findall(r"'([^']*)'", choices)
            hint = suggest(value, names)
            what = "a subcommand" if name in ("command", "config_command") else name
            return (f"{what}: got {value!r}, expected one of {', '.join(names)}"
                    + (f" ({hint})" if hint else ""))
        m = re.fullmatch(r"unrecognized arguments: (.*)", message)
        if m:
            first = m.group(1).split()[0]
            options = [o for a in self._actions for o in a.option_strings]
            hint = suggest(first.split("=")[0], options) if first.startswith("-") else ""
            return (f"unrecognized argument(s): {m.group(1)}"
                    + (f" ({hint})" if hint else ""))
        m = re.fullmatch(r"the following arguments are required: (command|config_command)",
                         message)
        if m:
            names = [n for a in self._actions if isinstance(a, argparse._SubParsersAction)
                     for n in a.choices]
            return f"a subcommand is required, expected one of {', '.join(names)}"
        return re.sub(r"^argument (\S+): ", r"\1: ", message)

    def subparser(self, name: str) -> OneLineParser | None:
        """The parser of subcommand ``name``, if there is one."""
        for a in self._actions:
            if isinstance(a, argparse._SubParsersAction) and name in a.choices:
                return a.choices[name]
        return None


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="TOML configuration file")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override one key, e.g. --set swarm.n_duavs=30 (repeatable)")
    p.add_argument("--seed", type=int, help="root seed (overrides sim.seed)")
    p.add_argument("--preset", metavar="NAME",
                   help="start from a named model, e.g. 'literal' (the model before SPEC 13)")


def _load(args: argparse.Namespace) -> Any:
    from duavnet.config import load_config

    return load_config(args.config, args.overrides, args.seed, preset=args.preset)


def _fmt(v: Any, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.1f}{unit}"
    return f"{v}{unit}"


def summary(rec: dict[str, Any]) -> str:
    """A readable multi-line summary of a run record."""
    lines = [f"duavnet run  seed {rec['seed']}  config {rec['config_hash']}  "
             f"{rec['n_duavs']} dUAVs"]
    if rec["success"]:
        t = _fmt(rec["mission_time"])
        lines.append(f"  result      SUCCESS: mUAV escorted out at t = {t}")
    else:
        lines.append(f"  result      MISSION FAILED: mUAV still inside at t = "
                     f"{_fmt(rec['end_time'])} (the time limit sim.max_time)")
    from duavnet.explain import converged_text, glossary_lines

    if "first_ch_time" in rec:
        lines.append(
            f"  clustering  first CH t = {_fmt(rec.get('first_ch_time'))}, "
            f"{converged_text(rec)}, clusters at end "
            f"{_fmt(rec.get('clusters_end'))}, clusterless at end "
            f"{_fmt(rec.get('clusterless_end'))}")
        if "max_branch_len" in rec:
            lines.append(f"              longest branch {_fmt(rec['max_branch_len'])} dUAVs "
                         f"(its leaf has w_B = {_fmt(rec['max_branch_len'])})")
    if "escort_start" in rec:
        lines.append(f"  mission     escort from t = {_fmt(rec.get('escort_start'))}, "
                     f"chase->escort {_fmt(rec.get('chase_to_escort'))}, "
                     f"escort->chase {_fmt(rec.get('escort_to_chase'))}")
    kinds = sorted(k[5:] for k in rec if k.startswith("sent_") and rec[k])
    per = ", ".join(f"{k} {rec['sent_' + k]}" for k in kinds)
    lines.append(f"  messages    sent {rec['messages']} ({per})")
    from duavnet.network import DROP_CAUSES

    drops = ", ".join(f"{c} {rec['dropped_' + c]}" for c in DROP_CAUSES if rec.get("dropped_" + c))
    lines.append(f"              delivered {rec['messages_delivered']}, dropped "
                 f"{rec['messages_dropped']}{' (' + drops + ')' if drops else ''}, "
                 f"{rec['bytes_sent']} bytes")
    if "sighting_age_mean" in rec:
        lines.append(f"  monitor     first mUAV sample t = {_fmt(rec.get('muav_detected'))}, "
                     f"age of the CHs' samples {_fmt(rec.get('sighting_age_mean'), ' ticks')} "
                     "(mean)")
    lines.append(f"  physics     collisions {rec.get('collisions')}, min dUAV-mUAV distance "
                 f"{_fmt(rec.get('min_distance_muav'), ' u')}")
    lines.append(f"  cost        {rec['wall_time_s']:.2f} s wall, {rec['events']} events")
    lines.extend(glossary_lines(rec))
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    """``duavnet run``."""
    from duavnet.record import jsonable
    from duavnet.simulation import run

    cfg = _load(args)
    if args.trace is not None:
        from duavnet.trace import check_trace_out

        check_trace_out(args.trace)  # fail before the run, not after it
    from duavnet.progress import is_terminal

    # the live bar only for a person at a terminal: never with --json nor in a pipe
    rec = run(cfg, trace=args.trace, progress=not args.json and is_terminal(sys.stderr))
    if args.json:
        print(json.dumps(jsonable(rec), sort_keys=False))
    else:
        print(summary(rec))
        if args.trace:
            print(f"  trace       {args.trace}")
    return 0


def cmd_config_show(args: argparse.Namespace) -> int:
    """``duavnet config show``: the TOML, each key's unit and meaning in a comment above it."""
    from duavnet.config import to_toml
    from duavnet.explain import annotated_toml

    print(annotated_toml(to_toml(_load(args))), end="")
    return 0


def package_version() -> str:
    """The installed duavnet's version (package metadata), else the source tree's."""
    from importlib import metadata

    try:
        return metadata.version("duavnet")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        from duavnet import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``duavnet`` command."""
    # the help shows plain text: the module docstring's first line without its reST markup
    parser = OneLineParser(prog="duavnet", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--version", action="version", version=f"duavnet {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    p = sub.add_parser("run", help="run one defense mission")
    _add_config_args(p)
    p.add_argument("--json", action="store_true", help="print the run record as one JSON object")
    p.add_argument("--trace", metavar="OUT.parquet", help="write a Parquet trace")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("config", help="configuration tools")
    csub = p.add_subparsers(dest="config_command", required=True, parser_class=OneLineParser)
    ps = csub.add_parser("show", help="print the full effective configuration as TOML")
    _add_config_args(ps)
    ps.set_defaults(func=cmd_config_show)
    from duavnet.explain import cmd_config_explain

    pe = csub.add_parser("explain", help="what a key (or a section) means: unit, default, docs")
    pe.add_argument("key", metavar="KEY", help="a key such as swarm.eps_d, or a section")
    pe.set_defaults(func=cmd_config_explain)

    for hook in EXTRA_COMMANDS:
        hook(sub)
    return parser


#: Functions ``f(subparsers)`` adding further subcommands (study, report, replay, ...).
EXTRA_COMMANDS: list[Callable[[Any], None]] = []


def _study_commands(sub: Any) -> None:
    # the parsers only: the study package is imported when its command runs
    from duavnet.report.command import add_commands as add_report_command
    from duavnet.study_args import add_commands

    add_commands(sub)
    add_report_command(sub)


EXTRA_COMMANDS.append(_study_commands)


def one_blas_thread() -> None:
    """Give numpy's BLAS one thread, unless the user chose: ``OPENBLAS_NUM_THREADS=1`` by default.

    One reason: a run's matrix products are small ((K, 3) by (3, D)); a second
    BLAS thread only spins. With one, ``duavnet run --set sim.max_time=1``
    takes about half the CPU time (numpy starts no thread pool), a 1000-dUAV
    tick about 7 % less, and a study's workers do not crowd the cores with
    BLAS threads; the records are the same. It acts only if numpy is not
    imported yet (``import duavnet.cli`` does not import it) and sets the
    variable only where it is unset, so the study workers this process starts
    inherit it and a user's own setting wins.
    """
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``duavnet`` command; returns the exit status."""
    one_blas_thread()
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # reported by the subcommand's parser, which knows its options
        owner = parser.subparser(args.command) or parser
        if getattr(args, "config_command", None):
            owner = owner.subparser(args.config_command) or owner
        owner.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return int(args.func(args) or 0)
    except DuavnetError as e:
        print(f"duavnet: error: {e}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:  # an optional package (or a broken install): what to install
        from duavnet.extras import missing_message

        print(f"duavnet: error: {missing_message(e.name or str(e))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # SIGINT; a study also turns SIGTERM into one
        import signal

        # a study's interrupt says what is stored and how to continue (duavnet.study.Interrupted)
        print(f"duavnet: {str(e) or 'interrupted'}", file=sys.stderr)
        return 128 + int(getattr(e, "signum", signal.SIGINT))
    except BrokenPipeError:  # e.g. `duavnet run | head`: the reader left, not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """``duavnet replay``."""
    from duavnet.replay import write_replay

    out = write_replay(args.trace, args.out)
    print(f"replay {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


def cmd_snapshot(args: argparse.Namespace) -> int:
    """``duavnet snapshot``."""
    from duavnet.snapshot import write_snapshot

    print(f"snapshot {write_snapshot(args.trace, args.at, args.out)}")
    return 0


def _replay_commands(sub: Any) -> None:
    p = sub.add_parser("replay", help="write a self-contained 3-D HTML replay of a trace")
    p.add_argument("trace", metavar="TRACE.parquet", help="trace from duavnet run --trace")
    p.add_argument("--out", required=True, metavar="FILE.html", help="HTML file to write")
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser("snapshot", help="write a 3-D PNG picture of one moment of a trace")
    p.add_argument("trace", metavar="TRACE.parquet", help="trace from duavnet run --trace")
    p.add_argument("--at", required=True, metavar="TICK|PHASE",
                   help="a tick, or clustering, formation, chase, escort")
    p.add_argument("--out", required=True, metavar="FILE.png", help="PNG file to write")
    p.set_defaults(func=cmd_snapshot)


EXTRA_COMMANDS.append(_replay_commands)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
