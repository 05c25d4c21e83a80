"""A fleet store's address: which kind of store it names, and the address in words with no secret in it.

A store is an SQLite file (a path) or a PostgreSQL database, named as libpq names one: a URI
(``postgresql://user:password@host:port/db?host=/run/pg&password=...``, ``postgres://`` too) or a keyword/value
string (``host=/run/pg dbname=fleet user=pantomon password='...'``). A password may be in the URI's userinfo, in
its query (``password=``, ``sslpassword=``, the key possibly percent-encoded), or a keyword's value (possibly
quoted, with backslash escapes). Every place that prints an address prints :func:`redact` of it, and every message
a driver gives about it goes through :func:`scrub`, which also hides each secret wherever else it appears (a
libpq error quotes the string it could not parse). Nothing here parses strictly: a malformed address is redacted
as well as it can be, never refused, so that the message refusing it can be printed. The way to give a password
without writing it into an address is ``PGPASSWORD`` or a ``~/.pgpass`` file (docs/usage.md).
"""

from __future__ import annotations

import re
import urllib.parse
from pathlib import Path

HIDDEN = "***"
SECRET_KEYS = frozenset({"password", "sslpassword"})
"""The libpq connection parameters whose values are secrets."""
URI_PREFIXES = ("postgresql://", "postgres://")
LIBPQ_KEYWORDS = frozenset({
    "host", "hostaddr", "port", "dbname", "user", "password", "passfile", "channel_binding", "connect_timeout",
    "client_encoding", "options", "application_name", "fallback_application_name", "keepalives",
    "keepalives_idle", "keepalives_interval", "keepalives_count", "tcp_user_timeout", "replication",
    "gssencmode", "sslmode", "requiressl", "sslcompression", "sslcert", "sslkey", "sslpassword", "sslrootcert",
    "sslcrl", "sslcrldir", "sslsni", "requirepeer", "ssl_min_protocol_version", "ssl_max_protocol_version",
    "krbsrvname", "gsslib", "gssdelegation", "service", "target_session_attrs", "load_balance_hosts",
    "require_auth", "sslcertmode"})
"""libpq's connection parameters (PostgreSQL 15-16): a string whose first word is one of them followed by ``=`` is
a keyword/value connection string."""

_FIRST_KEYWORD = re.compile(r"\s*([A-Za-z_]+)\s*=")
_KEYWORD_VALUE = re.compile(r"(?<![A-Za-z_])(?P<key>[A-Za-z_]+)(?P<eq>\s*=\s*)"
                            r"(?P<value>'(?:[^'\\]|\\.)*(?:'|$)|[^\s']*)")
_QUERY_PARAM = re.compile(r"(?P<lead>[?&])(?P<key>[^=&#]*)=(?P<value>[^&#]*)")


def is_uri(location: str | Path) -> bool:
    """Whether an address is a ``postgresql://`` (or ``postgres://``) URI.

    Parameters
    ----------
    location : str or pathlib.Path
        A store's address: a file's path, a URI or a keyword/value string.

    Returns
    -------
    bool
        True for a URI.
    """
    return isinstance(location, str) and location.strip().lower().startswith(URI_PREFIXES)


def is_keyword_value(location: str | Path) -> bool:
    """Whether an address is a libpq keyword/value connection string (``host=... dbname=...``).

    Parameters
    ----------
    location : str or pathlib.Path
        A store's address: a file's path, a URI or a keyword/value string.

    Returns
    -------
    bool
        True when its first word is a libpq keyword followed by ``=``.
    """
    if not isinstance(location, str):
        return False
    m = _FIRST_KEYWORD.match(location)
    return m is not None and m.group(1) in LIBPQ_KEYWORDS


def is_postgres(location: str | Path) -> bool:
    """Whether an address names a PostgreSQL database (a URI or a keyword/value string), not a file.

    Parameters
    ----------
    location : str or pathlib.Path
        A store's address: a file's path, a URI or a keyword/value string.

    Returns
    -------
    bool
        True for a PostgreSQL database, False for a file's path.

    Examples
    --------
    >>> is_postgres("postgresql://db.depot/fleet"), is_postgres("dbname=fleet"), is_postgres("fleet.db")
    (True, True, False)
    """
    return is_uri(location) or is_keyword_value(location)


def _unquote_value(value: str) -> str:
    if value.startswith("'"):
        inner = value[1:-1] if len(value) > 1 and value.endswith("'") else value[1:]
        return re.sub(r"\\(.)", r"\1", inner)
    return value


def _uri_parts(uri: str) -> tuple[str, str, str]:
    """(scheme and ``://``, the part before the query, the query with its ``?``; ``""`` when none)."""
    scheme_end = uri.index("://") + 3
    rest = uri[scheme_end:]
    cut = rest.find("?")
    return uri[:scheme_end], rest if cut < 0 else rest[:cut], "" if cut < 0 else rest[cut:]


def _userinfo_password(head: str) -> tuple[int, int] | None:
    """Where the password is in a URI's part before the query (start, end), or None.

    The userinfo is taken up to the last ``@``, so a password holding an unencoded ``@`` or ``/`` is hidden whole.
    """
    at = head.rfind("@")
    if at < 0:
        return None
    colon = head.find(":", 0, at)
    return None if colon < 0 else (colon + 1, at)


def secrets(location: str | Path) -> list[str]:
    """Every secret an address holds, in each form it may be printed in.

    Parameters
    ----------
    location : str or pathlib.Path
        A store's address: a file's path, a URI or a keyword/value string.

    Returns
    -------
    list of str
        The secrets as written, percent-decoded and unquoted, longest first; empty for an address that holds none
        (a file's path).
    """
    text = str(location)
    found: list[str] = []
    if "://" in text:  # a URI, or what looks like one: redacted as one
        _, head, query = _uri_parts(text)
        span = _userinfo_password(head)
        if span is not None and span[1] > span[0]:
            found.append(head[span[0]:span[1]])
        for m in _QUERY_PARAM.finditer(query):
            if urllib.parse.unquote(m.group("key")).strip().lower() in SECRET_KEYS and m.group("value"):
                found.append(m.group("value"))
    else:
        for m in _KEYWORD_VALUE.finditer(text):
            if m.group("key").lower() in SECRET_KEYS and m.group("value"):
                found += [m.group("value"), _unquote_value(m.group("value"))]
    out: set[str] = set()
    for s in found:
        out |= {s, urllib.parse.unquote(s), urllib.parse.unquote_plus(s)}
    return sorted((s for s in out if s), key=len, reverse=True)


def redact(location: str | Path) -> str:
    """An address in words, with every secret replaced by ``***`` (see the module docstring).

    Parameters
    ----------
    location : str or pathlib.Path
        A store's address: a file's path, a URI or a keyword/value string.

    Returns
    -------
    str
        The address, anything but its secrets as given.

    Examples
    --------
    >>> redact("postgresql://fleet:s3cret@db.depot/fleet?sslmode=require")
    'postgresql://fleet:***@db.depot/fleet?sslmode=require'
    >>> redact("host=/run/pg dbname=fleet password='a b'")
    'host=/run/pg dbname=fleet password=***'
    """
    text = str(location)
    if "://" in text:
        scheme, head, query = _uri_parts(text)
        span = _userinfo_password(head)
        if span is not None:
            head = head[:span[0]] + HIDDEN + head[span[1]:]

        def hide_param(m: re.Match[str]) -> str:
            if urllib.parse.unquote(m.group("key")).strip().lower() in SECRET_KEYS:
                return f"{m.group('lead')}{m.group('key')}={HIDDEN}"
            return m.group(0)

        text = scheme + head + _QUERY_PARAM.sub(hide_param, query)
    else:
        def hide_keyword(m: re.Match[str]) -> str:
            if m.group("key").lower() in SECRET_KEYS:
                return f"{m.group('key')}{m.group('eq')}{HIDDEN}"
            return m.group(0)

        text = _KEYWORD_VALUE.sub(hide_keyword, text)
    return scrub(text, location, redacted=False)


def scrub(text: str, location: str | Path, redacted: bool = True) -> str:
    """A message about a store with no secret of its address in it.

    Parameters
    ----------
    text : str
        The message (a driver's, which may quote the address).
    location : str or pathlib.Path
        The store's address.
    redacted : bool
        Whether to replace the address itself by :func:`redact` of it.

    Returns
    -------
    str
        ``text`` with the address redacted and every secret of it, wherever it appears, replaced by ``***``.
    """
    if redacted and str(location):
        text = text.replace(str(location), redact(location))
    for secret in secrets(location):
        text = text.replace(secret, HIDDEN)
    return text


__all__ = ["HIDDEN", "LIBPQ_KEYWORDS", "SECRET_KEYS", "is_keyword_value", "is_postgres", "is_uri", "redact",
           "scrub", "secrets"]
