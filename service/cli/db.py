"""``lubmon db``: create and upgrade the database schema (Alembic migrations)."""

from __future__ import annotations

import argparse
import contextlib
import sys

from service.cli._options import add_database_url_option

DESCRIPTION = """\
Manage the database schema. The database is LUBMON_DATABASE_URL (default: SQLite file lubmon.db under
LUBMON_DATA_DIR, ./var) or --database-url. lubmon never creates tables by itself: run
'lubmon db upgrade' after installing or updating lubmon, before 'lubmon serve'.

commands:
  upgrade [REV]    apply migrations up to REV (default: head, all of them); safe to repeat
  downgrade REV    revert migrations down to REV; refused, changing nothing, where it would delete
                   stored data (a table with rows, or a column of one) unless --drop-data is given
                   ('base' drops every lubmon table)
  current          print the revision the database is at and the head revision
  check            exit 0 if the database is at head and matches the declared schema, 1 otherwise"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "db",
        help="migrate the database schema (upgrade, downgrade, current, check)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_database_url_option(parser)
    actions = parser.add_subparsers(dest="db_command", metavar="ACTION", required=True)
    upgrade = actions.add_parser("upgrade", help="apply migrations (default: up to head)")
    upgrade.add_argument("revision", nargs="?", default="head", help="target revision (default: head)")
    upgrade.set_defaults(handler=run)
    downgrade = actions.add_parser("downgrade", help="revert migrations down to a revision")
    downgrade.add_argument("revision", help="target revision, or 'base' to remove every lubmon table")
    downgrade.add_argument(
        "--drop-data",
        action="store_true",
        help="downgrade even where that deletes stored data (back the database up first)",
    )
    downgrade.set_defaults(handler=run)
    actions.add_parser("current", help="show the database's revision and the head").set_defaults(handler=run)
    actions.add_parser("check", help="exit 1 unless the schema is at head with no drift").set_defaults(
        handler=run
    )


def run(args: argparse.Namespace) -> int:
    from service.cli._common import cannot_use, first_line, load_settings

    settings = load_settings(database_url=args.database_url)
    if settings is None:
        return 2

    from alembic.util import CommandError
    from sqlalchemy.exc import IntegrityError, SQLAlchemyError

    from service.db import migrate
    from service.db.engine import describe_url
    from service.logs import configure_logging

    configure_logging("warning")
    url = settings.database_url
    where = describe_url(url)
    try:
        # Where the database stood once this process held the migration lock: read before the lock, it
        # would be stale whenever another process migrated while this one waited.
        before = None
        if args.db_command == "upgrade":
            before = migrate.upgrade(url, args.revision)
        elif args.db_command == "downgrade":
            before = migrate.downgrade(url, args.revision, drop_data=args.drop_data)
        status = migrate.status(url)
        if before is not None and before.current != status.current:
            was = ", ".join(before.current) or "empty"
            print(f"{where}: migrated from {was} to {', '.join(status.current) or 'base'}")
        print(f"{where}: {status.describe()}")
        if args.db_command == "check":
            if not status.at_head:
                return 1
            differences = migrate.schema_differences(url)
            for difference in differences:
                print(f"  differs from the declared schema: {difference}")
            return 1 if differences else 0
    except (migrate.DataLossError, migrate.UncheckableDowngradeError) as exc:
        print(
            f"lubmon db: refused, nothing was changed: {exc}. Back the database up (docs/operations.md, "
            "'Backups'), then add --drop-data to downgrade anyway",
            file=sys.stderr,
        )
        return 2
    except migrate.MigrationIntegrityError as exc:
        print(f"lubmon db: refused, nothing was changed: {exc}", file=sys.stderr)
        return 1
    except migrate.UnknownRevisionError as exc:
        ids = migrate.revision_ids()
        known = ", ".join((*ids[:-1], f"{ids[-1]} (head)")) if ids else "none"
        print(
            f"lubmon db: {exc}; the revisions are {known}, and 'base' is before the first "
            "('lubmon db current' shows the database's)",
            file=sys.stderr,
        )
        return 2
    except CommandError as exc:  # a target Alembic refuses, such as a relative step beyond the history
        with contextlib.suppress(SQLAlchemyError):
            # Alembic cannot start from a revision it has no script for; say what that means instead.
            if (ahead := migrate.status(url)).ahead:
                print(f"lubmon db: {where} is {ahead.describe()}", file=sys.stderr)
                return 2
        print(
            f"lubmon db: {first_line(exc)} ('lubmon db current' shows the database's revision)",
            file=sys.stderr,
        )
        return 2
    except IntegrityError as exc:
        # PostgreSQL checks a new constraint against the stored rows inside the migration's one
        # transaction, which is rolled back; "cannot use" read as if the server were unreachable.
        print(
            f"lubmon db: refused, nothing was changed: the stored data breaks a constraint the migration "
            f"adds: {first_line(exc)}",
            file=sys.stderr,
        )
        return 1
    except SQLAlchemyError as exc:
        return cannot_use("db", url, exc)
    except OSError as exc:
        # A SQLite database whose directory or file cannot be made (a path through a regular file, a
        # read-only or missing mount): the migration lock creates both before anything else runs.
        if isinstance(exc, FileExistsError):  # mkdir of a directory where a file is
            why = f"{exc.filename} exists and is not a directory"
        elif exc.filename and exc.strerror:
            why = f"cannot create {exc.filename}: {exc.strerror}"
        else:
            why = first_line(exc)
        print(f"lubmon db: cannot use {where}: {why}", file=sys.stderr)
        return 1
    return 0
