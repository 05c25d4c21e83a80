"""The console page's protocol: the frames the server pushes, the actions the page asks for.

**Frames** (Server-Sent Events on ``/api/stream``, one JSON object per event; also ``GET /api/snapshot``)::

    {"protocol": "pantomon/console/1", "seq": 41, "base": 40,      # base: the frame this one follows (null: full)
     "status": {...},                                             # the rig, the test, the verdict, diagnostics,
                                                                  # what is missing, the log (always complete)
     "history": {...},                                            # the unit's earlier tests (when it changed)
     "curves": {"trace_frame": {"rev", "offset", "from", "meta", "cols"}, ...}}

A curve's delta (:meth:`pantomon_core.console.series.Curve.delta`) is applied by the page as: a new ``rev`` drops
the curve; drop the points before ``offset``; keep the points before ``from``; append ``cols``. A frame whose
``base`` is not the last frame the page applied means it missed one: it reconnects and is sent a full frame
(``base`` null). The server never lets that happen on its side: each page's frames are built for it when it can
take them (a slow page gets fewer, each carrying everything since its last; the ticks it missed are counted as
dropped frames).

**Actions** (``POST /api/action``, JSON ``{"action": NAME}``, ``{"action": "set_unit_id", "unit_id": ID}``; the
header ``X-Pantomon-Console: 1`` required): each goes to the node that owns the rule, through its own service or
parameter, and its answer comes back as ``{"ok": bool, "message": str}``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from pantomon_core.errors import ConsoleError, PantomonError
from pantomon_core.io.events import check_unit_id

PROTOCOL = "pantomon/console/1"
TRANSITIONS = ("configure", "activate", "deactivate", "cleanup")
"""The exciter's lifecycle transitions the page offers (``ros2 lifecycle set /exciter ...``)."""
ACTIONS = (*TRANSITIONS, "start", "abort", "set_unit_id")
ACTION_HEADER = "X-Pantomon-Console"
"""A request header a cross-site form cannot send: an action without it is refused (no other site's page in the
rig computer's browser can start a test)."""
MAX_ACTION_BYTES = 4096
LEVELS = ("OK", "WARN", "ERROR", "STALE")
"""``diagnostic_msgs/DiagnosticStatus`` levels 0..3 by name."""


@dataclass(frozen=True)
class Action:
    """One thing the operator asked for: ``name`` (one of :data:`ACTIONS`) and, for ``set_unit_id``, the unit
    (empty: none)."""

    name: str
    unit_id: str = ""

    @property
    def urgent(self) -> bool:
        """The abort goes first, ahead of anything else asked for."""
        return self.name == "abort"


@dataclass(frozen=True)
class ActionResult:
    """The answer of the node that took the action: whether it did, and its words (a refusal says why)."""

    ok: bool
    message: str

    def as_dict(self) -> dict[str, object]:
        return {"ok": self.ok, "message": self.message}


def parse_action(body: bytes) -> Action:
    """The action in a request's body.

    Raises:
        ConsoleError: not JSON, not an object, an unknown action, or a bad unit id.
    """
    if len(body) > MAX_ACTION_BYTES:
        raise ConsoleError(f"action request larger than {MAX_ACTION_BYTES} bytes")
    try:
        data = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConsoleError(f"action request is not JSON: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("action"), str):
        raise ConsoleError('action request must be an object with "action"')
    name = data["action"]
    if name not in ACTIONS:
        raise ConsoleError(f"unknown action {name!r}; one of {', '.join(ACTIONS)}")
    if name != "set_unit_id":
        return Action(name)
    unit = data.get("unit_id", "")
    if not isinstance(unit, str):
        raise ConsoleError("unit_id must be a string")
    unit = unit.strip()
    if unit:
        try:
            check_unit_id(unit)
        except PantomonError as exc:
            raise ConsoleError(str(exc)) from exc
    return Action(name, unit)


def level_name(level: int) -> str:
    """A diagnostic level's name (an unknown one: ``LEVEL n``)."""
    return LEVELS[level] if 0 <= level < len(LEVELS) else f"LEVEL {level}"


__all__ = ["ACTIONS", "ACTION_HEADER", "LEVELS", "PROTOCOL", "TRANSITIONS", "Action", "ActionResult", "level_name",
           "parse_action"]
