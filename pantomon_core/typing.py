"""The array types of the package: one name for each, so that a signature says what it takes.

The shapes and units are in each function's docstring; these aliases only say the dtype.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
"""An array of float64 (stamps in s, accelerations in m/s^2, ...)."""
IntArray = npt.NDArray[np.int64]
"""An array of int64 (stamps in ns, counts, offsets)."""
ByteArray = npt.NDArray[np.uint8]
"""An array of bytes (serialised records)."""

__all__ = ["ByteArray", "FloatArray", "IntArray"]
