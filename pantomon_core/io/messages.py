"""JSON messages (on ``std_msgs/String``) and their schemas in ``msgs_json/``.

The schemas are the source of truth; every message built or received is validated with
``jsonschema`` against them.
"""

from __future__ import annotations

import json
import sys
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pantomon_core.errors import MessageError

if TYPE_CHECKING:
    import jsonschema

SCHEMA_NAMES = ("test_event", "phase", "verdict", "baseline")


def schema_dir() -> Path:
    """Where the schemas are: ``msgs_json/`` beside the packages (a source tree), else the data installed with them
    (a wheel's or colcon's ``PREFIX/share/pantomon/msgs_json`` for ``PREFIX/lib/pythonX.Y/site-packages``), else
    under ``sys.prefix``."""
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
    if name not in SCHEMA_NAMES:
        raise MessageError(f"no schema called {name!r}; known: {', '.join(SCHEMA_NAMES)}")
    path = schema_dir() / f"{name}.schema.json"
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


_NUMBER = {"type": "number"}


@cache
def _validator(name: str) -> jsonschema.protocols.Validator:
    """The schema's validator, with arrays of numbers (a phase message's trajectories: thousands of points)
    checked in one pass instead of one validator step per element: the same verdict, a hundred times faster."""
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


def validate(name: str, message: Any) -> None:
    """Raise :class:`MessageError` (with the first violation) if ``message`` breaks schema ``name``."""
    errors = sorted(_validator(name).iter_errors(message), key=lambda e: list(e.path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.path) or "(root)"
        raise MessageError(f"{name} message invalid at {where}: {e.message}")


def _no_constants(token: str) -> Any:
    raise MessageError(f"{token} is not a JSON number")


def encode(name: str, message: dict[str, Any]) -> str:
    """Validate and serialise a message to JSON text (NaN and infinities refused)."""
    validate(name, message)
    try:
        return json.dumps(message, separators=(",", ":"), allow_nan=False)
    except (ValueError, TypeError) as exc:
        raise MessageError(f"{name} message cannot be serialised: {exc}") from None


def decode(name: str, text: str) -> dict[str, Any]:
    """Parse and validate JSON text; anything wrong raises :class:`MessageError`."""
    try:
        message = json.loads(text, parse_constant=_no_constants)
    except MessageError as exc:
        raise MessageError(f"{name} message is not valid JSON: {exc}") from None
    except (json.JSONDecodeError, TypeError, RecursionError, ValueError) as exc:
        raise MessageError(f"{name} message is not JSON: {exc}") from None
    validate(name, message)
    if not isinstance(message, dict):
        raise MessageError(f"{name} message must be a JSON object")
    return message


def test_event(test_id: str, event: str, stamp_s: float, excitation: dict[str, Any] | None = None,
               reason: str | None = None, unit_id: str | None = None) -> dict[str, Any]:
    """A test event: ``start``, ``release``, ``end`` or ``abort`` of test ``test_id`` at ``stamp_s``, of the
    pantograph ``unit_id`` (its serial; None: not named)."""
    msg: dict[str, Any] = {"event": event, "test_id": test_id}  # what happened first (``ros2 topic echo``)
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
