"""A store's address printed without its password (pantomon_core.io.store_address), in every form libpq accepts
one: the URI's userinfo, its query (``password=``, ``sslpassword=``, a percent-encoded key), and keyword/value
strings (quoted, with escapes, or not); malformed addresses redacted as well, never raising. Each form is checked
with libpq's own parser (psycopg's ``conninfo_to_dict``) to hold the password the test gave it, then the address
and a message quoting it are checked to hold it nowhere, by example and for arbitrary passwords (hypothesis)."""

from __future__ import annotations

import urllib.parse

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantomon_core.io.store_address import is_postgres, redact, scrub, secrets

PW = "s3cr:t@/?&='x"


def _libpq_password(address: str) -> str | None:
    from psycopg.conninfo import conninfo_to_dict

    return conninfo_to_dict(address).get("password")  # type: ignore[return-value]


def _quoted(value: str) -> str:
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


def forms(pw: str) -> dict[str, str]:
    """The password in each form libpq accepts."""
    enc = urllib.parse.quote(pw, safe="")
    return {
        "userinfo": f"postgresql://pantomon:{enc}@db.example:5432/fleet",
        "userinfo, postgres scheme, several hosts": f"postgres://pantomon:{enc}@h1:5432,h2:5433/fleet",
        "query": f"postgresql://pantomon@/fleet?host=/run/pg&password={enc}",
        "query, key percent-encoded": f"postgresql://pantomon@/fleet?host=/run/pg&pass%77ord={enc}",
        "query, sslpassword": f"postgresql://pantomon@/fleet?sslpassword={enc}&sslmode=require",
        "keyword/value, quoted": f"host=/run/pg dbname=fleet user=pantomon password={_quoted(pw)}",
        "keyword/value, spaces round =": f"host=/run/pg  password = {_quoted(pw)} dbname=fleet",
    }


@pytest.mark.parametrize("form", list(forms(PW)))
def test_every_form_libpq_accepts_is_redacted(form: str) -> None:
    address = forms(PW)[form]
    if "sslpassword" not in form:
        assert _libpq_password(address) == PW  # the form is one libpq reads the password from
    shown = redact(address)
    assert PW not in shown and urllib.parse.quote(PW, safe="") not in shown
    assert "***" in shown
    assert is_postgres(address)
    message = f'connection to {address} failed: password authentication failed ("{PW}")'
    assert PW not in scrub(message, address) and urllib.parse.quote(PW, safe="") not in scrub(message, address)


def test_what_is_not_secret_is_kept() -> None:
    assert redact("postgresql://pantomon:pw@db.example:5432/fleet?sslmode=require") == \
        "postgresql://pantomon:***@db.example:5432/fleet?sslmode=require"
    assert redact("postgresql://pantomon@/fleet?host=/run/pg&password=pw") == \
        "postgresql://pantomon@/fleet?host=/run/pg&password=***"
    assert redact("host=/run/pg dbname=fleet password='a b' user=u") == "host=/run/pg dbname=fleet password=*** user=u"
    assert redact("postgresql://pantomon@/fleet?host=/run/pg") == "postgresql://pantomon@/fleet?host=/run/pg"
    assert redact("/var/lib/pantomon/fleet.db") == "/var/lib/pantomon/fleet.db"
    assert not is_postgres("/var/lib/pantomon/fleet.db") and not is_postgres("fleet=1.db")


@pytest.mark.parametrize("address", ["postgresql://[bad", "postgresql://u:pw@[bad", "postgresql://u:pw@h/d?password",
                                     "host=/x password", "host=/x password='unterminated", "postgresql://", "password=",
                                     "postgresql://u:p%zz@h/d", "\x00postgresql://u:pw@h"])
def test_malformed_addresses_are_redacted_without_raising(address: str) -> None:
    shown = redact(address)
    assert "pw" not in shown.replace("postgresql", "") and "unterminated" not in shown
    assert isinstance(scrub(f"invalid URI: {address}", address), str)


passwords = st.text(st.characters(min_codepoint=33, max_codepoint=0x2FF, exclude_characters="\\"), min_size=4,
                    max_size=24)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(pw=passwords)
def test_no_password_is_ever_shown(pw: str) -> None:
    for form, address in forms(pw).items():
        if "sslpassword" not in form:
            assert _libpq_password(address) == pw, form
        message = f"libpq: invalid connection option in {address!r} near {pw}"
        for shown in (redact(address), scrub(message, address)):
            assert pw not in shown, (form, shown)
            assert urllib.parse.quote(pw, safe="") not in shown, (form, shown)
        assert pw in secrets(address) or urllib.parse.quote(pw, safe="") in secrets(address)
