"""JSON messages (on ``std_msgs/String``) and their schemas in ``msgs_json/``.

The schemas are the source of truth; every message built or received is validated against them. A message is
first checked by :func:`conforms`, an exact reading of the keywords the schemas use that imports nothing (a
command's start-up would otherwise pay a seventh of a second for ``jsonschema``); a message it refuses, or one it
cannot decide (a keyword it does not know, a value of no JSON type), goes to ``jsonschema``, whose verdict is
final and whose words the error carries.
"""

from __future__ import annotations

import json
import re
import sys
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pantomon_core.errors import MessageError

if TYPE_CHECKING:
    import jsonschema

SCHEMA_NAMES = ("test_event", "phase", "verdict", "baseline")


def schema_dir() -> Path:
    """Where the schemas are.

    Returns
    -------
    pathlib.Path
        ``msgs_json/`` beside the packages (a source tree), else the data installed with them (a wheel's or
        colcon's ``PREFIX/share/pantomon/msgs_json`` for ``PREFIX/lib/pythonX.Y/site-packages``), else that
        directory under ``sys.prefix``.
    """
    here = Path(__file__).resolve()
    source = here.parents[2] / "msgs_json"
    if source.is_dir():
        return source
    if len(here.parents) > 5:
        installed = here.parents[5] / "share" / "pantomon" / "msgs_json"
        if installed.is_dir():
            return installed
    return Path(sys.prefix) / "share" / "pantomon" / "msgs_json"


@cache
def schema(name: str) -> dict[str, Any]:
    """A message schema, read once.

    Parameters
    ----------
    name : str
        The schema's name, one of :data:`SCHEMA_NAMES`.

    Returns
    -------
    dict of str to object
        The JSON schema.

    Raises
    ------
    MessageError
        No schema has that name.
    """
    if name not in SCHEMA_NAMES:
        raise MessageError(f"no schema called {name!r}; known: {', '.join(SCHEMA_NAMES)}")
    path = schema_dir() / f"{name}.schema.json"
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


_NUMBER = {"type": "number"}


@cache
def _validator(name: str) -> jsonschema.protocols.Validator:
    """The schema's validator, with arrays of numbers checked in one pass.

    A phase message's trajectories hold thousands of points: one pass instead of one validator step per element
    gives the same verdict a hundred times faster.
    """
    import jsonschema  # here: importing the message helpers stays light (the command line's start-up)

    s = schema(name)
    base = jsonschema.validators.validator_for(s)
    base.check_schema(s)
    items = base.VALIDATORS["items"]

    def numeric_items(validator: Any, sub: Any, instance: Any, where: Any) -> Any:
        if sub == _NUMBER and isinstance(instance, list):
            for index, item in enumerate(instance):
                if isinstance(item, bool) or not isinstance(item, (int, float)):
                    yield jsonschema.ValidationError(f"{item!r} is not of type 'number'", path=(index,))
            return
        yield from items(validator, sub, instance, where)

    fast = jsonschema.validators.extend(base, {"items": numeric_items})  # type: ignore[no-untyped-call]
    return fast(s)  # type: ignore[no-any-return]


class Undecided(Exception):
    """:func:`conforms` cannot decide (``jsonschema`` decides).

    It met a keyword it does not read, a reference it does not follow, or a value of no plain JSON type.
    """


DRAFT_2020_12 = "https://json-schema.org/draft/2020-12/schema"
ANNOTATIONS = frozenset({"$schema", "$comment", "$defs", "title", "description", "default", "examples",
                         "deprecated", "readOnly", "writeOnly"})
"""Keywords that assert nothing."""
_PLAIN = (dict, list, str, int, float, bool, type(None))
_TYPES: dict[str, Any] = {
    "object": lambda v: type(v) is dict,
    "array": lambda v: type(v) is list,
    "string": lambda v: type(v) is str,
    "boolean": lambda v: type(v) is bool,
    "null": lambda v: v is None,
    "number": lambda v: type(v) is int or type(v) is float,
    "integer": lambda v: type(v) is int or (type(v) is float and v.is_integer()),
}
"""JSON Schema's types as ``jsonschema`` reads them (a bool is no number), for values of the plain types."""


def _equal(a: Any, b: Any) -> bool:
    """``enum`` and ``const`` equality as ``jsonschema`` has it: ``True`` is not ``1``, ``1`` is ``1.0``."""
    if a is b:
        return True
    if type(a) not in _PLAIN or type(b) not in _PLAIN:
        raise Undecided(f"a value of type {type(b).__name__ if type(a) in _PLAIN else type(a).__name__}")
    if type(a) is str or type(b) is str:
        return bool(a == b)
    if type(a) is list and type(b) is list:
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if type(a) is dict and type(b) is dict:
        return len(a) == len(b) and all(k in b and _equal(v, b[k]) for k, v in a.items())
    if type(a) is bool or type(b) is bool:
        return type(a) is type(b) and a == b
    return bool(a == b)


def _resolve(root: dict[str, Any], ref: Any) -> Any:
    if not isinstance(ref, str) or not ref.startswith("#"):
        raise Undecided(f"$ref {ref!r}")
    node: Any = root
    for part in ref[1:].split("/")[1:] if ref != "#" else []:
        part = part.replace("~1", "/").replace("~0", "~")
        if not isinstance(node, dict) or part not in node:
            raise Undecided(f"$ref {ref!r}")
        node = node[part]
    return node


def conforms(schema: Any, instance: Any, root: Any = None) -> bool:
    """Whether a value conforms to a JSON schema, exactly as ``jsonschema`` decides.

    Parameters
    ----------
    schema : object
        The schema (JSON Schema draft 2020-12), or a part of it.
    instance : object
        Parsed JSON: dict, list, str, int, float, bool or None.
    root : object, optional
        The whole schema a ``$ref`` is resolved in; None: ``schema`` itself.

    Returns
    -------
    bool
        Whether ``instance`` conforms.

    Raises
    ------
    Undecided
        Any keyword but those below, a reference outside the schema, or a value of another type (a tuple, a
        numpy scalar): ``jsonschema`` decides those.

    Notes
    -----
    The keywords the message schemas use: ``type``, ``enum``, ``const``, the string, number, array and object
    bounds, ``pattern`` (``re.search``, as ``jsonschema``), ``properties``, ``required``, ``additionalProperties``,
    ``items``, ``allOf``, ``anyOf``, ``oneOf``, ``not``, ``if``/``then``/``else`` and ``$ref`` within the schema.
    """
    if root is None:
        root = schema
        if type(schema) is dict and schema.get("$schema", DRAFT_2020_12) != DRAFT_2020_12:
            raise Undecided(f"$schema {schema['$schema']!r}")  # another draft reads some keywords otherwise
    if schema is True:
        return True
    if schema is False:
        return False
    if type(schema) is not dict:
        raise Undecided("a schema that is neither an object nor a boolean")
    t = type(instance)
    if t not in _PLAIN:
        raise Undecided(f"a value of type {t.__name__}")
    number = t is int or t is float
    for key, sub in schema.items():
        if key in ANNOTATIONS or (key == "$id" and schema is root):
            continue
        if key == "type":
            names = sub if isinstance(sub, list) else [sub]
            if any(n not in _TYPES for n in names):
                raise Undecided(f"type {sub!r}")
            if not any(_TYPES[n](instance) for n in names):
                return False
        elif key == "enum":
            if not any(_equal(e, instance) for e in sub):
                return False
        elif key == "const":
            if not _equal(instance, sub):
                return False
        elif key in ("minLength", "maxLength", "pattern"):
            if t is str and ((key == "minLength" and len(instance) < sub) or
                             (key == "maxLength" and len(instance) > sub) or
                             (key == "pattern" and re.search(sub, instance) is None)):
                return False
        elif key in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
            if number and ((key == "minimum" and instance < sub) or (key == "maximum" and instance > sub) or
                           (key == "exclusiveMinimum" and instance <= sub) or
                           (key == "exclusiveMaximum" and instance >= sub)):
                return False
        elif key in ("minItems", "maxItems"):
            if t is list and ((key == "minItems" and len(instance) < sub) or
                              (key == "maxItems" and len(instance) > sub)):
                return False
        elif key == "items":
            if t is list and not _items_conform(sub, instance, root):
                return False
        elif key == "required":
            if t is dict and any(k not in instance for k in sub):
                return False
        elif key == "properties":
            if t is dict and not all(conforms(s, instance[k], root) for k, s in sub.items() if k in instance):
                return False
        elif key == "additionalProperties":
            if t is dict:
                if "patternProperties" in schema:
                    raise Undecided("patternProperties")
                known = schema.get("properties", {})
                if not all(conforms(sub, v, root) for k, v in instance.items() if k not in known):
                    return False
        elif key == "allOf":
            if not all(conforms(s, instance, root) for s in sub):
                return False
        elif key == "anyOf":
            if not any([conforms(s, instance, root) for s in sub]):  # each decided: Undecided is never hidden
                return False
        elif key == "oneOf":
            if sum(conforms(s, instance, root) for s in sub) != 1:
                return False
        elif key == "not":
            if conforms(sub, instance, root):
                return False
        elif key == "if":
            branch = "then" if conforms(sub, instance, root) else "else"
            if branch in schema and not conforms(schema[branch], instance, root):
                return False
        elif key in ("then", "else"):
            continue  # with "if"
        elif key == "$ref":
            if not conforms(_resolve(root, sub), instance, root):
                return False
        else:
            raise Undecided(f"keyword {key!r}")
    return True


def _items_conform(sub: Any, items: list[Any], root: Any) -> bool:
    if sub == _NUMBER:  # arrays of numbers (a phase message's trajectories) in one pass
        kinds = {type(x) for x in items}
        if kinds <= {int, float}:
            return True
        if kinds <= set(_PLAIN):
            return False
        raise Undecided("an array holding values of no plain JSON type")
    return all(conforms(sub, x, root) for x in items)


def prepare(name: str) -> None:
    """Build a schema's ``jsonschema`` validator now (importing jsonschema).

    Parameters
    ----------
    name : str
        The schema's name, one of :data:`SCHEMA_NAMES`.

    Notes
    -----
    A long-running process (a node) calls it at start-up, so that the first message :func:`conforms` refuses
    costs no import in a callback.
    """
    _validator(name)


def validate(name: str, message: Any) -> None:
    """Check a message against its schema.

    Parameters
    ----------
    name : str
        The schema's name, one of :data:`SCHEMA_NAMES`.
    message : object
        The message, parsed JSON.

    Raises
    ------
    MessageError
        The message breaks the schema: the error names the first violation and where it is.
    """
    try:
        if conforms(schema(name), message):
            return
    except (Undecided, TypeError, ValueError, re.error, RecursionError):
        pass  # jsonschema decides
    errors = sorted(_validator(name).iter_errors(message), key=lambda e: list(e.path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.path) or "(root)"
        raise MessageError(f"{name} message invalid at {where}: {e.message}")


def _no_constants(token: str) -> Any:
    raise MessageError(f"{token} is not a JSON number")


def encode(name: str, message: dict[str, Any]) -> str:
    """Validate and serialise a message to JSON text.

    Parameters
    ----------
    name : str
        The schema's name, one of :data:`SCHEMA_NAMES`.
    message : dict of str to object
        The message.

    Returns
    -------
    str
        Its compact JSON text.

    Raises
    ------
    MessageError
        The message breaks its schema, or holds NaN, an infinity or a value JSON cannot hold.
    """
    validate(name, message)
    try:
        return json.dumps(message, separators=(",", ":"), allow_nan=False)
    except (ValueError, TypeError) as exc:
        raise MessageError(f"{name} message cannot be serialised: {exc}") from exc


def decode(name: str, text: str) -> dict[str, Any]:
    """Parse and validate JSON text.

    Parameters
    ----------
    name : str
        The schema's name, one of :data:`SCHEMA_NAMES`.
    text : str
        The message's JSON text.

    Returns
    -------
    dict of str to object
        The message.

    Raises
    ------
    MessageError
        The text is not JSON (NaN and infinities included), breaks the schema, or is not an object.
    """
    try:
        message = json.loads(text, parse_constant=_no_constants)
    except MessageError as exc:
        raise MessageError(f"{name} message is not valid JSON: {exc}") from exc
    except (json.JSONDecodeError, TypeError, RecursionError, ValueError) as exc:
        raise MessageError(f"{name} message is not JSON: {exc}") from exc
    validate(name, message)
    if not isinstance(message, dict):
        raise MessageError(f"{name} message must be a JSON object")
    return message


def test_event(test_id: str, event: str, stamp_s: float, excitation: dict[str, Any] | None = None,
               reason: str | None = None, unit_id: str | None = None, release: int | None = None) -> dict[str, Any]:
    """A test event, validated.

    Parameters
    ----------
    test_id : str
        The test's id.
    event : str
        ``start``, ``release``, ``end`` or ``abort``.
    stamp_s : float
        When, s (ROS time).
    excitation : dict of str to object, optional
        The test's excitation (a start event's).
    reason : str, optional
        Why (an abort's).
    unit_id : str, optional
        The pantograph's unit id, its serial; None: not named.
    release : int, optional
        A release event's number, from 1.

    Returns
    -------
    dict of str to object
        The event message.

    Raises
    ------
    MessageError
        The event breaks its schema (an unknown event, a test id or unit id of another form).
    """
    msg: dict[str, Any] = {"event": event, "test_id": test_id}  # what happened first (``ros2 topic echo``)
    if release is not None:
        msg["release"] = int(release)
    if unit_id is not None:
        msg["unit_id"] = unit_id
    msg["stamp_s"] = float(stamp_s)
    if reason is not None:
        msg["reason"] = reason
    if excitation is not None:
        msg["excitation"] = excitation
    msg["schema"] = "pantomon/test_event/1"
    validate("test_event", msg)
    return msg
