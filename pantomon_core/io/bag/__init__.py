"""rosbag2 bags: reading the topics the analysis needs (:func:`read_bag`) and writing bags (:class:`BagWriter`).

The reader is one interface over the sources of :data:`~pantomon_core.io.bag.sources.SOURCES` (pantomon's own
reader of the MCAP format, the standard library's sqlite3, rosbags' public reader), chosen for each bag by its
storage and compression; every problem it meets is a :class:`~pantomon_core.errors.BagError`, the one error of this
package.

Modules: :mod:`.reader` (``read_bag``, ``BagContents``, ``ImuSeries``), :mod:`.sources` (the reader protocol and
the table), :mod:`.metadata` (``metadata.yaml``), :mod:`.storage_mcap`, :mod:`.storage_sqlite3`,
:mod:`.storage_rosbags`, :mod:`.typesys` (rosbags' typestore, loaded only where a message is built or read
generically), :mod:`.writer` (``BagWriter``).
"""

from pantomon_core.errors import BagError
from pantomon_core.io.bag.reader import BagContents, ImuSeries, prepare_reading, read_bag
from pantomon_core.io.bag.typesys import imu_message, typestore
from pantomon_core.io.bag.writer import BagWriter

__all__ = ["BagContents", "BagError", "BagWriter", "ImuSeries", "imu_message", "prepare_reading", "read_bag",
           "typestore"]
