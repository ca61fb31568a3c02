"""Helpers shared by the command modules (not a command itself: the leading underscore hides it)."""

from __future__ import annotations

import sys
from typing import Any

from service.settings import ENV_PREFIX, Settings, unknown_variables


def load_settings(**overrides: Any) -> Settings | None:
    """Settings from the environment with command-line ``overrides`` (None values ignored).

    Each keyword is the field of a command-line option (``port`` for ``--port``). Prints what is wrong
    and returns None when the configuration does not validate; a message names the option when the
    value came from the command line, else the ``LUBMON_`` variable. ``LUBMON_`` variables that are no
    setting get a warning on stderr (:func:`service.settings.unknown_variables`), and are ignored.
    """
    from pydantic import ValidationError

    for warning in unknown_variables():
        print(f"lubmon: warning: {warning}", file=sys.stderr)
    given = {key: value for key, value in overrides.items() if value is not None}
    try:
        return Settings(**given)
    except ValidationError as exc:
        print("lubmon: invalid configuration:", file=sys.stderr)
        printed = set()
        for error in exc.errors():
            # The setting is the first part of the location; further parts name the members of a union
            # ('constrained-int'), which mean nothing to whoever set the variable.
            field = str(error["loc"][0]) if error["loc"] else "settings"
            name = "--" + field.replace("_", "-") if field in given else ENV_PREFIX + field.upper()
            # A validator's ValueError arrives as "Value error, <field>: <why>"; the name says the rest.
            message = error["msg"].removeprefix("Value error, ").removeprefix(f"{field}: ")
            if (name, message) not in printed:
                printed.add((name, message))
                print(f"  {name}: {message}", file=sys.stderr)
        return None


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message, or its type's name when it has none."""
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


def cannot_use(command: str, database_url: str, exc: BaseException) -> int:
    """Print that ``lubmon COMMAND`` cannot use the database (password masked); exit status 1."""
    from service.db.engine import describe_url

    print(f"lubmon {command}: cannot use {describe_url(database_url)}: {first_line(exc)}", file=sys.stderr)
    return 1


def refuse_unmigrated(command: str, settings: Settings) -> int | None:
    """Exit status 1, after saying why, unless the database of ``settings`` holds lubmon's schema.

    The key commands act on the service's database; run elsewhere, such as with another working
    directory and so another ``./var``, they would meet a database that does not exist (and SQLite would
    create an empty file for it) or one that was never migrated. This says so, and how to reach the
    service's database, instead of the SQL error; an unreachable server is told as :func:`cannot_use`.
    A database behind this lubmon's head (an older lubmon migrated it) is refused too, naming its
    revision and 'lubmon db upgrade'. Creates no SQLite file. None when the database is migrated.
    """
    from sqlalchemy.exc import SQLAlchemyError

    from service.db import migrate
    from service.db.engine import describe_url

    try:
        status = migrate.status(settings.database_url)
    except SQLAlchemyError as exc:
        return cannot_use(command, settings.database_url, exc)
    if status.current and not status.at_head and not status.ahead:
        # Migrated by an older lubmon (a 'pip install' of this one, 'db upgrade' not yet run): the key
        # table may not exist yet, and the SQL error said only "no such table: api_keys".
        print(
            f"lubmon {command}: {describe_url(settings.database_url)} is {status.describe()}",
            file=sys.stderr,
        )
        return 1
    if status.current:
        return None
    print(
        f"lubmon {command}: {describe_url(settings.database_url)} is no lubmon database yet "
        f"({status.describe()}); if the service uses another one, give its LUBMON_DATA_DIR or "
        "LUBMON_DATABASE_URL (or --database-url)",
        file=sys.stderr,
    )
    return 1
