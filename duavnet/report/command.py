"""The ``duavnet report`` command."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def cmd_report(args: Any) -> int:
    """``duavnet report``."""
    from duavnet.report.provenance import check_default_out
    from duavnet.report.write import write_report
    from duavnet.study.parse import _n
    from duavnet.study.storage import read_manifest

    manifest = read_manifest(args.results)
    out = Path(args.out) if args.out else Path("reports") / manifest["study"]["name"]
    if not args.out and not args.force:
        check_default_out(manifest, args.results, out)
    paths = write_report(args.results, out, force=args.force)
    print(f"report written: {paths['md']} and {paths['html']} "
          f"({_n(paths['figures'], 'figure')})")
    return 0


_REPORT_EPILOG = """\
Without --out the report goes to reports/NAME. If that directory already holds
a report written from other results (another study run, e.g. the committed
report) or one that does not say where it came from, the command stops instead
of replacing it: give --out DIR, or --force to replace it. An explicit --out is
written if it holds no report files or a report duavnet wrote (its figures of
an older report are replaced, other files kept); report files that duavnet did
not write (a report.md without its first line "<!-- duavnet report of ... -->")
are replaced only with --force, and their figures are never removed.
"""


def add_commands(sub: Any) -> None:
    """Add ``report`` to the ``duavnet`` subcommand parsers."""
    import argparse

    p = sub.add_parser("report", help="write report.md + report.html from study results",
                       epilog=_REPORT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", metavar="RESULTS_DIR", help="a study results directory")
    p.add_argument("--out", metavar="DIR", help="output directory (default reports/NAME)")
    p.add_argument("--force", action="store_true",
                   help="replace the report in the default reports/NAME even if it was written "
                        "from other results, or report files duavnet did not write in --out")
    p.set_defaults(func=cmd_report)
