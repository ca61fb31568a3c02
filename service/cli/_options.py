"""Options that several commands share, defined once (argparse only, so building the parser stays fast)."""

from __future__ import annotations

import argparse
import re
from typing import Any

#: What a negative number looks like on the command line: argparse's own pattern (-5, -0.2, -.5) and
#: the exponent forms it misses (-2e-1, -1E+3, -.5e2), which it would otherwise take for options.
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


class LubmonArgumentParser(argparse.ArgumentParser):
    """The parser of ``lubmon`` and, through ``add_subparsers``, of every subcommand.

    It differs from argparse's in one thing: a value such as ``-2e-1`` is a negative number, not an
    unknown option, as ``-0.2`` already is.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # Private, but read only in ArgumentParser._parse_optional; add_subparsers builds every
        # subcommand's parser with this class, so one place covers them all.
        self._negative_number_matcher = NEGATIVE_NUMBER


# The scopes of service.security.SCOPES, repeated here because importing it would import FastAPI while
# the parser is built; tests/service/test_cli.py checks that the two agree.
KEY_SCOPES = ("ingest", "read", "metrics", "admin")


def add_database_url_option(parser: argparse.ArgumentParser) -> None:
    """``--database-url``: the database a command acts on instead of LUBMON_DATABASE_URL."""
    parser.add_argument("--database-url", help="database to act on (default: LUBMON_DATABASE_URL)")


def add_scope_option(parser: argparse.ArgumentParser) -> None:
    """``--scope``, one or more times: the scopes of an API key."""
    parser.add_argument(
        "--scope",
        action="append",
        required=True,
        choices=KEY_SCOPES,
        help="a scope of the key; repeat for several",
    )
