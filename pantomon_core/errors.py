"""Errors raised by pantomon_core.

Every error a user can provoke with bad input derives from :class:`PantomonError`; the command line
turns them into a one-line message and a non-zero exit code, never a traceback.
"""

from __future__ import annotations


class PantomonError(Exception):
    """Base of every error pantomon reports to a user."""


class ParameterError(PantomonError, ValueError):
    """A model parameter, parameter file or fault specification is invalid."""


class ShakerLimitError(PantomonError, ValueError):
    """An excitation would take the shaker beyond its stroke, force, velocity or frequency limits."""


class SensorConfigError(PantomonError, ValueError):
    """An accelerometer model configuration is invalid."""


class BagError(PantomonError):
    """A rosbag2 bag cannot be read or written."""


class AnalysisError(PantomonError):
    """A recording cannot be analysed (the reason says why)."""


class BaselineError(PantomonError):
    """A baseline file is missing, corrupt or does not fit the recording."""


class MessageError(PantomonError, ValueError):
    """A JSON message does not conform to its schema."""


class StoreError(PantomonError):
    """A fleet store cannot be opened, read or written: missing, corrupt, not a pantomon store, of a newer schema,
    or its server cannot be reached (the file is left unchanged)."""


class DamagedRecordError(StoreError):
    """A test stored in a fleet store cannot be read back (a damaged row): named with its unit and test."""

    def __init__(self, message: str, unit_id: str | None, test_id: str) -> None:
        super().__init__(message)
        self.unit_id = unit_id
        self.test_id = test_id


class ConsoleError(PantomonError):
    """The operator's console cannot serve its page (a bad address, port or token file), or a request to it is
    refused (malformed, or not allowed from where it came)."""


EXIT_OK = 0
"""Exit code: the command did what was asked (a bag judged UNKNOWN was still judged)."""
EXIT_FAILED = 1
"""Exit code: the command ran, and what it checked failed (``pantomon demo``: a test aborted, UNKNOWN, wrongly
judged, or judged otherwise than from its bag)."""
EXIT_ERROR = 2
"""Exit code: bad input, a refusal or a failure, with a one-line message on stderr (never a traceback)."""
EXIT_INTERRUPTED = 130
"""Exit code: interrupted (Ctrl-C), as a shell reports SIGINT."""
EXIT_BROKEN_PIPE = 141
"""Exit code: the reader of the output went away (``pantomon history X | head -1``), as a shell reports SIGPIPE;
nothing is printed."""
