"""The one door to storage.

- :mod:`vpdr.io.sequence`: the on-disk layout of an input sequence (what users' captures and the
  synthetic generator both write) and of its evaluation-only ground truth.
- :mod:`vpdr.io.store`: the per-sequence Zarr store of (K, g, D) that reconstruction writes and
  training reads. Only this module knows the array names and attributes.
"""

from vpdr.io.store import SequenceData, Store, StoreError, open_store, read_store, write_store

__all__ = ["SequenceData", "Store", "StoreError", "open_store", "read_store", "write_store"]
