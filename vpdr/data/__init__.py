"""Training data: Siamese frame pairs streamed from per-sequence Zarr stores."""

from vpdr.data.pairs import DataConfig, PairBatches, frame_to_input, list_usable_stores

__all__ = ["DataConfig", "PairBatches", "frame_to_input", "list_usable_stores"]
