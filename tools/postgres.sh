#!/usr/bin/env bash
# PostgreSQL 15 (Debian's postgresql-15 package) for the fleet store's tests against a real server:
# tests/core/io/test_fleet.py starts a throwaway server of its own (initdb in a temporary directory, as the postgres user
# when run as root) and stops it. Installs the package when no initdb is found, apt-get exists and this runs as
# root; otherwise says what is missing (those tests then fail under CI=true, and skip elsewhere). Idempotent.
set -euo pipefail
found() {
    command -v initdb >/dev/null 2>&1 || compgen -G "/usr/lib/postgresql/*/bin/initdb" >/dev/null
}
if found; then
    exit 0
fi
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = "0" ]; then
    if (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql-15 >/dev/null); then
        exit 0
    fi
    echo "postgres.sh: could not install postgresql-15; the fleet store's PostgreSQL tests will fail under CI" >&2
else
    echo "postgres.sh: PostgreSQL is not installed (as root: apt-get install postgresql-15); the fleet store's" \
         "PostgreSQL tests will skip (fail under CI)" >&2
fi
