"""``sprayplan report``: rebuild report.html for a finished run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("report", help="rebuild report.html of a run folder",
                       description="Rebuild the self-contained report.html of a run folder written by "
                                   "`sprayplan demo --out DIR` (metrics, coverage, trajectory, areas).")
    p.add_argument("run_dir", type=Path, help="run folder")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from sprayplan.report import write_report

    path = write_report(args.run_dir)
    print(f"wrote {path}")
    return 0
