"""``lubmon keys``: create, list and revoke API keys."""

from __future__ import annotations

import argparse
import sys

from service.cli._options import add_database_url_option, add_scope_option

DESCRIPTION = """\
Manage the API keys that clients send as 'Authorization: Bearer <key>'. The database keeps only each key's
id, name, scopes and SHA-256 hash; 'create' prints the key once and it cannot be shown again. Scopes:
ingest (post readings and events), read (assets, calibrations, stages, history, spectra), metrics
(/metrics) and admin (create and change assets, upload calibrations; implies the others).

While no key exists lubmon serves only on loopback and asks no key; once one exists, every request but
/healthz, /readyz, /problems, the API docs and the web page's own files (/ui/) needs one.

commands:
  create --name NAME --scope SCOPE [--scope SCOPE ...]   make a key and print it (once)
  list                                                   print id, scopes, created, revoked, name
  revoke KEY_ID                                          revoke a key; a running service refuses it
                                                         within LUBMON_AUTH_CACHE_S (default 1 s)"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "keys",
        help="create, list and revoke API keys",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_database_url_option(parser)
    actions = parser.add_subparsers(dest="keys_command", metavar="ACTION", required=True)
    create = actions.add_parser("create", help="make a new key and print it once")
    create.add_argument("--name", required=True, help="who or what uses the key, e.g. 'gateway hall 3'")
    add_scope_option(create)
    create.set_defaults(handler=run)
    actions.add_parser("list", help="list the keys (never the secrets)").set_defaults(handler=run)
    revoke = actions.add_parser("revoke", help="revoke a key by its id")
    revoke.add_argument(
        "key_id", help="the id that 'list' shows (the 12 hex digits after lbm_), or the whole key"
    )
    revoke.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from service.cli._common import cannot_use, load_settings, refuse_unmigrated

    settings = load_settings(database_url=args.database_url)
    if settings is None:
        return 2

    from sqlalchemy.exc import SQLAlchemyError

    from service.db import repositories
    from service.db.engine import engine_from_settings
    from service.db.session import session_factories
    from service.db.tables import NAME_MAX_LENGTH, utc_now
    from service.security import check_scopes, generate_key, key_id_of

    if (refused := refuse_unmigrated("keys", settings)) is not None:
        return refused
    engine = engine_from_settings(settings)
    sessions = session_factories(engine)
    try:
        if args.keys_command == "create":
            name = args.name.strip()
            if not 1 <= len(name) <= NAME_MAX_LENGTH:
                print(f"lubmon keys: --name must have 1 to {NAME_MAX_LENGTH} characters", file=sys.stderr)
                return 2
            new = generate_key()
            with sessions.write() as session, session.begin():
                repositories.add_api_key(
                    session,
                    key_id=new.key_id,
                    name=name,
                    scopes=check_scopes(args.scope),
                    key_sha256=new.key_sha256,
                )
            print(new.key)
            scopes = ", ".join(check_scopes(args.scope))
            print(f"created key {new.key_id} ({scopes}); this is the only time it is shown", file=sys.stderr)
        elif args.keys_command == "list":
            with sessions.read() as session:
                keys = repositories.list_api_keys(session)
            line = "{:<12}  {:<25}  {:<26}  {:<26}  {}"
            print(line.format("key_id", "scopes", "created", "revoked", "name"))
            for row in keys:
                revoked = row.revoked_at.isoformat(timespec="seconds") if row.revoked_at else "-"
                created = row.created_at.isoformat(timespec="seconds")
                print(line.format(row.key_id, ",".join(row.scopes), created, revoked, row.name))
        else:
            # A whole key pasted instead of its id names that id; any other text that starts like a key
            # is never echoed (it may be most of a secret).
            key_id = args.key_id.strip()
            if key_id.startswith("lbm_"):
                whole_key_id = key_id_of(key_id)
                if whole_key_id is None:
                    print(
                        "lubmon keys: KEY_ID is the 12 hex digits after 'lbm_' ('lubmon keys list' shows "
                        "them), or the whole key; this is neither",
                        file=sys.stderr,
                    )
                    return 2
                key_id = whole_key_id
            with sessions.write() as session, session.begin():
                key = repositories.get_api_key(session, key_id=key_id)
                if key is None:
                    print(f"lubmon keys: no key with id {key_id!r}", file=sys.stderr)
                    return 1
                revoked_before = key.revoked_at
                if revoked_before is None:
                    key.revoked_at = utc_now()
            if revoked_before is None:
                print(f"revoked key {key_id}")
            else:
                when = revoked_before.isoformat(timespec="seconds")
                print(f"key {key_id} was already revoked (at {when}); nothing changed")
    except SQLAlchemyError as exc:
        return cannot_use("keys", settings.database_url, exc)
    finally:
        engine.dispose()
    return 0
