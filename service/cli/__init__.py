"""The ``lubmon`` command.

Each module in this package is one subcommand group: it defines ``register(subparsers)``, which adds
its parser and sets ``handler`` to a function taking the parsed namespace and returning an exit code.
Modules are found by name, so a new command is a new module and nothing else changes.

Every command keeps one convention for its exit status (:data:`EXIT_STATUS`, shown under each
command's ``--help``): 0 success, 1 the work failed although the command line was usable, 2 bad usage
or input, as argparse itself exits for a usage error.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import textwrap
from collections.abc import Callable, Sequence

from service import package_version

Handler = Callable[[argparse.Namespace], int]

# Wrapped here, for the commands whose help keeps its own line breaks (RawDescriptionHelpFormatter).
EXIT_STATUS = textwrap.fill(
    "exit status: 0 success; 1 the work failed although the command line was usable (a solver did not "
    "converge, the database could not be reached, a check found a problem, or the stored state refused "
    "the change, as for an unknown or revoked key); 2 bad usage or input (an unknown or missing option, "
    "a value out of range, a file named on the command line that cannot be read, parsed or written, or "
    "an option this installation cannot serve).",
    width=79,
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand module registered."""
    from service.cli._options import LubmonArgumentParser

    parser = LubmonArgumentParser(
        prog="lubmon",
        description=(
            "lubmon: online lubrication condition monitoring. It computes oil film thickness, wear "
            "surface roughness, contact resonance frequency and its amplitude from sensor data, and "
            "identifies the lubrication stage (good lubrication, normal wear, severe wear) with a "
            "probability for each. Run 'lubmon COMMAND --help' for a command's options."
        ),
        epilog=EXIT_STATUS,
    )
    parser.add_argument("--version", action="version", version=f"lubmon {package_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        module.register(sub)
    for command in sub.choices.values():
        command.epilog = EXIT_STATUS if command.epilog is None else f"{command.epilog}\n\n{EXIT_STATUS}"
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    return handler(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
