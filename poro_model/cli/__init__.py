"""Command line: ``poro-model SUBCOMMAND CASE [options]``.

One module per group of subcommands (``solve``: response, sweep, waves; ``tables``: table,
receptance; ``fmu``: build-fmu, demo; ``practice``: dispersion,
critical-speed, study), each adding its parsers and command functions; ``common``
holds what they share. Options override the case file. With ``--json`` one JSON object is printed
on stdout (complex numbers as ``[re, im]``; lengths m, displacements m, speeds m/s, frequencies
Hz); without it a short aligned table. Bad input (case file, options) gives exactly one line
``poro-model: error: <message>`` on stderr and exit code 2, with nothing on stdout.

The solver modules are imported inside the command functions, so ``--help`` is fast.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ..case import CaseError
from ..ground.materials import ParameterError
from . import fmu, practice, solve, tables
from .common import EXIT_USAGE, PROG, Parser, UsageError

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog=PROG,
        description="Railway track-ground dynamics: a Biot poroviscoelastic layered ground "
                    "under a moving harmonic rectangular load. SI units; z and displacements "
                    "positive downward.",
    )
    from .. import __version__
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    for module in (solve, tables, fmu, practice):
        module.add_parsers(sub)
    return parser


def _fail(message: str) -> int:
    message = " ".join(str(message).split())  # exactly one line
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        return _fail(exc)
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0) if not isinstance(exc.code, str) else _fail(exc.code)
    try:
        text = args.func(args)
    except (CaseError, ParameterError, UsageError) as exc:
        return _fail(exc)
    sys.stdout.write(text + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

