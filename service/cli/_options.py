"""Options that several commands share, defined once (argparse only, so building the parser stays fast)."""

from __future__ import annotations

import argparse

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
