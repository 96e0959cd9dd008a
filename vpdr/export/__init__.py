"""Export reconstructed stores to the formats users' tools read (nerfstudio, COLMAP text)."""

from vpdr.export.writers import export_colmap_text, export_transforms_json

__all__ = ["export_colmap_text", "export_transforms_json"]
