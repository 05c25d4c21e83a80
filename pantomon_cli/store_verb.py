"""``pantomon store``: the fleet store itself: ``check`` (the full check, every damaged row named) and ``migrate``
(bring an older store to this pantomon's schema, the one step that changes it without recording a test)."""

from __future__ import annotations

import argparse

from pantomon_cli import options
from pantomon_core.errors import EXIT_FAILED, EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    from pantomon_core.io.fleet import SCHEMA_VERSION

    with options.open_db(args.db, read_only=True, verify=False) as store:
        found = store.check()
    older = (f" (older than this pantomon's {SCHEMA_VERSION}: read as it is; `pantomon store migrate --db "
             f"{found.location}` migrates it)" if found.schema_version < SCHEMA_VERSION else "")
    print(f"fleet store {found.location}: schema version {found.schema_version}{older}, {found.tests} test(s) of "
          f"{found.units} unit(s)")
    if found.ok:
        print("intact: the integrity check passes, every test reads back, each is kept once")
        return EXIT_OK
    for problem in found.problems:
        print(f"  {problem}")
    print(f"{len(found.problems)} problem(s) found{' (the first ones)' if len(found.problems) >= 100 else ''}")
    return EXIT_FAILED


def cmd_migrate(args: argparse.Namespace) -> int:
    from pantomon_core.errors import StoreError
    from pantomon_core.io.fleet import migrate_store, redact

    try:
        before, after = migrate_store(args.db)
    except StoreError as exc:
        raise StoreError(f"--db: {exc}") from exc
    if before == after:
        print(f"fleet store {redact(args.db)} is at schema version {after} already: nothing to migrate")
    else:
        print(f"fleet store {redact(args.db)} migrated from schema version {before} to {after} (in one transaction; "
              f"a pantomon older than this one now refuses it as newer)")
    return EXIT_OK


def add_parser(sub: argparse._SubParsersAction, help: str) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "store", help=help,
        description="The fleet store itself (an SQLite file or a PostgreSQL database; `pantomon analyse --db` and "
                    "the health judge's fleet_db write it, `pantomon history` and `pantomon report --db` only read "
                    "it). `check`: the full integrity check, every stored test read back and each kept once; exit "
                    "code 0 when intact, 1 when something is damaged (each problem listed, a damaged test named "
                    "with its unit and test), 2 when the store cannot be opened. `migrate`: bring a store of an "
                    "older schema to this pantomon's (the verbs that only read read an older store as it is, those "
                    "that write migrate it when they open it).")
    steps = p.add_subparsers(dest="step", metavar="STEP", required=True)
    check = steps.add_parser("check", help="the full check of a store, every damaged row named",
                             description="The full check of a fleet store, read only: SQLite's integrity check, "
                                         "every stored test read back (a damaged one named with its unit and "
                                         "test), each test kept once. Exit code 0 when intact, 1 when something "
                                         "is damaged, 2 when the store cannot be opened.")
    options.add_db(check, "the store to check (only read)", required=True)
    check.set_defaults(func=cmd_check)
    migrate = steps.add_parser("migrate", help="migrate a store to this pantomon's schema",
                               description="Migrate a fleet store of an older schema to this pantomon's, in one "
                                           "transaction (a missing store is not created; a newer one is refused). "
                                           "Exit code 0 when the store is at this pantomon's schema, 2 when it "
                                           "cannot be opened or migrated.")
    options.add_db(migrate, "the store to migrate", required=True)
    migrate.set_defaults(func=cmd_migrate)
