"""The ``granular-ms`` command line: a thin layer over the public API."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from granular_ms import __version__
from granular_ms.errors import GranularMSError

#: Sub-command modules under ``granular_ms.commands``, in the order ``--help`` lists them.
COMMANDS = ("info", "triaxial", "pivs", "dem", "dic", "demo")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="granular-ms",
        description="Multiscale modelling of granular matter: grain-scale data (DEM, LIGGGHTS, "
        "3D-DIC) feeding a FEniCSx Drucker-Prager continuum.",
    )
    parser.add_argument("--version", action="version", version=f"granular-ms {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"granular_ms.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except GranularMSError as exc:
        # a problem the user can fix: one line, the traceback only with -v
        if args.verbose:
            logging.getLogger("granular_ms").exception("traceback")
        print(f"granular-ms {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"granular-ms {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
