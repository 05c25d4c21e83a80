"""Errors raised by pantomon_ros (beyond those of pantomon_core, which it passes on)."""

from __future__ import annotations

from pantomon_core.errors import PantomonError


class RigError(PantomonError):
    """The rig did not do what was asked within its deadline."""
