"""The ``sprayplan`` command line: one subcommand per module in sprayplan/commands/.

Exit codes: 0 success, 2 bad input (one line on stderr naming the file and what is
wrong), 1 internal failure.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from kinematics.errors import BadInput, FrameNotFound, SprayplanError

__all__ = ["build_parser", "main"]



def _command_modules() -> list[str]:
    """Every module in sprayplan/commands/ that defines ``add_parser``, sorted by name."""
    import pkgutil

    import sprayplan.commands as pkg

    return sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own exit code is 2 as well
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser with every subcommand registered."""
    import importlib

    parser = _Parser(
        prog="sprayplan",
        description="Automatic shotcrete spraying for tunnel rigs: perceive the bays between "
                    "steel arches, plan boom trajectories, simulate the sprayed thickness.",
    )
    from sprayplan import __version__

    parser.add_argument("--version", action="version", version=f"sprayplan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in _command_modules():
        importlib.import_module(f"sprayplan.commands.{name}").add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (BadInput, FrameNotFound) as e:
        print(f"sprayplan {args.command}: error: {e}", file=sys.stderr)
        return 2
    except SprayplanError as e:
        print(f"sprayplan {args.command}: failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
