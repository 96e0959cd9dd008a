"""Per-sequence Zarr store of (K, g, D): the contract between reconstruction and training.

Layout of ``<sequence>.zarr`` (Zarr v3, one chunk per frame along N)::

    K          (N, 3, 3) float64   intrinsics, OpenCV pixel centres, pixels
    R          (N, 3, 3) float64   world-to-camera rotation, p_cam = R p_world + T
    T          (N, 3)    float64   world-to-camera translation, in ``attrs["units"]``
    D          (N, H, W) float32   z-depth in ``attrs["units"]``, 0 where invalid
    D_conf     (N, H, W) float32   depth confidence in [0, 1]; 0 = invalid, 1 = fully trusted
    images     (N, H, W, 3) uint8  RGB frames, undistorted (pinhole K)
    frame_ids  (N,) int64          source frame numbers (into the video / rgb folder)
    masks      (N, H, W) bool      optional object masks (ground-truth stores only)

Attributes: ``schema_version``, ``category``, ``sequence``, ``source`` (``colmap``,
``kinectfusion`` or ``ground-truth``), ``units`` (``metres`` or ``sfm-units``), ``metric_scale``,
``pose_convention``, ``quality`` (dict of figures), ``complete`` (written last).

Writes are atomic: the store is written under a temporary name and renamed at the end, so a
killed writer never leaves a store that looks complete. Readers also check that every chunk
was written (a Zarr 3 store whose writer died opens fine and reads missing chunks as zeros).

Paths may also be fsspec URLs (``file://``, ``s3://``, ``gs://``, ...; the protocol's fsspec package,
e.g. s3fs or gcsfs, must be installed), with ``storage_options`` passed to fsspec. Object stores
have no atomic rename, so a URL store is written in place: an old store there is deleted first,
the ``complete`` attribute is written last, and readers refuse a store without it (plus the
chunk-count check).
``file://`` URLs take this fsspec path too (that is how it is tested); plain local paths keep the
atomic rename.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zarr

SCHEMA_VERSION = 1
SOURCES = ("colmap", "kinectfusion", "ground-truth")
UNITS = ("metres", "sfm-units")
POSE_CONVENTION = "world-to-camera: p_cam = R p_world + T; OpenCV axes (x right, y down, z forward)"

_ARRAYS = {  # name -> (dtype, per-frame tail shape as a function of (H, W))
    "K": (np.float64, lambda H, W: (3, 3)),
    "R": (np.float64, lambda H, W: (3, 3)),
    "T": (np.float64, lambda H, W: (3,)),
    "D": (np.float32, lambda H, W: (H, W)),
    "D_conf": (np.float32, lambda H, W: (H, W)),
    "images": (np.uint8, lambda H, W: (H, W, 3)),
    "frame_ids": (np.int64, lambda H, W: ()),
}
_OPTIONAL = {"masks": (np.bool_, lambda H, W: (H, W))}


class StoreError(RuntimeError):
    """A store is missing, incomplete or does not follow the schema."""


@dataclass
class SequenceData:
    """One sequence's (K, g, D) and frames, in memory.

    Attributes:
        K: (N, 3, 3) float64 intrinsics (OpenCV pixel centres).
        R: (N, 3, 3) float64 world-to-camera rotations.
        T: (N, 3) float64 world-to-camera translations (``units``).
        D: (N, H, W) float32 z-depth (``units``), 0 where invalid.
        D_conf: (N, H, W) float32 confidence in [0, 1], 0 where invalid.
        images: (N, H, W, 3) uint8 RGB.
        frame_ids: (N,) int64 source frame numbers.
        category, sequence: names.
        source: one of ``colmap``, ``kinectfusion``, ``ground-truth``.
        units: ``metres`` or ``sfm-units``.
        quality: figures from the reconstruction (registered fraction, errors, ...).
        masks: optional (N, H, W) bool object masks.
    """

    K: np.ndarray
    R: np.ndarray
    T: np.ndarray
    D: np.ndarray
    D_conf: np.ndarray
    images: np.ndarray
    frame_ids: np.ndarray
    category: str
    sequence: str
    source: str
    units: str
    quality: dict = field(default_factory=dict)
    masks: np.ndarray | None = None

    @property
    def metric_scale(self) -> bool:
        return self.units == "metres"

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field whose shape, dtype or value is wrong."""
        if self.source not in SOURCES:
            raise ValueError(f"source: expected one of {SOURCES}, got {self.source!r}")
        if self.units not in UNITS:
            raise ValueError(f"units: expected one of {UNITS}, got {self.units!r}")
        if self.images.ndim != 4:
            raise ValueError(f"images: expected (N, H, W, 3), got {self.images.shape}")
        N, H, W = self.images.shape[:3]
        specs = dict(_ARRAYS)
        if self.masks is not None:
            specs.update(_OPTIONAL)
        for name, (_, tail) in specs.items():
            a = getattr(self, name)
            want = (N, *tail(H, W))
            if tuple(a.shape) != want:
                raise ValueError(f"{name}: expected shape {want}, got {tuple(a.shape)}")
        if N == 0 and not self.quality.get("failure"):
            raise ValueError("a store needs at least one frame (an empty store must state "
                             "quality['failure'])")


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def is_url(path) -> bool:
    """True for an fsspec URL such as ``s3://bucket/x.zarr`` or ``file:///tmp/x.zarr``."""
    return isinstance(path, str) and "://" in path


def _storage_options(url: str, storage_options: dict | None) -> dict:
    opts = dict(storage_options or {})
    if url.startswith("file://"):
        opts.setdefault("auto_mkdir", True)  # the local filesystem does not create parents itself
    return opts


def write_store(path, data: SequenceData, storage_options: dict | None = None):
    """Write ``data`` to a Zarr store at ``path`` (a local path or an fsspec URL).

    Local paths are written atomically (temporary name, then rename). URLs are written in place
    with the ``complete`` attribute last (see the module docstring). An existing store at
    ``path`` is replaced. ``storage_options`` go to fsspec (URLs only), e.g. ``{"anon": False}``.

    Returns:
        The store's ``Path`` (local) or the URL string.
    """
    data.validate()
    if is_url(path):
        opts = _storage_options(path, storage_options)
        # mode="w" deletes what was there, so an old `complete` flag cannot survive a failed rewrite.
        root = zarr.open_group(path, mode="w", zarr_format=3, storage_options=opts)
        _write_group(root, data)
        return path
    path = Path(path)
    tmp = _tmp_path(path)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    _write_group(zarr.open_group(str(tmp), mode="w", zarr_format=3), data)
    if path.exists():
        shutil.rmtree(path)  # os.replace cannot replace a non-empty directory
    os.replace(tmp, path)
    return path


def _write_group(root: zarr.Group, data: SequenceData) -> None:
    N, H, W = data.images.shape[:3]
    specs = dict(_ARRAYS)
    if data.masks is not None:
        specs.update(_OPTIONAL)
    for name, (dtype, tail) in specs.items():
        shape = (N, *tail(H, W))
        # write_empty_chunks: an all-zero frame must still be written, or the completeness
        # check below could not tell it from a frame the writer never reached.
        arr = root.create_array(name, shape=shape, chunks=(1, *shape[1:]), dtype=dtype,
                                fill_value=0, config={"write_empty_chunks": True})
        arr[...] = np.asarray(getattr(data, name), dtype=dtype)
    root.attrs.update({
        "schema_version": SCHEMA_VERSION,
        "category": data.category,
        "sequence": data.sequence,
        "source": data.source,
        "units": data.units,
        "metric_scale": data.metric_scale,
        "pose_convention": POSE_CONVENTION,
        "quality": _jsonable(data.quality),
        "n_frames": int(N),
        "height": int(H),
        "width": int(W),
    })
    root.attrs["complete"] = True  # last: a store without it was not finished


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


class Store:
    """Read access to a complete store; arrays are lazy Zarr arrays (index them to load).

    Use :func:`open_store` to construct it.
    """

    def __init__(self, path, group: zarr.Group):
        self.path = path
        self._g = group
        self.attrs = dict(group.attrs)

    def __len__(self) -> int:
        return int(self._g["R"].shape[0])

    def __getitem__(self, name: str) -> zarr.Array:
        return self._g[name]

    @property
    def has_masks(self) -> bool:
        return "masks" in self._g

    @property
    def units(self) -> str:
        return self.attrs["units"]

    @property
    def metric_scale(self) -> bool:
        return bool(self.attrs["metric_scale"])

    def frame(self, i: int) -> dict:
        """Frame ``i`` as a dict of NumPy arrays: K, R, T, D, D_conf, image, frame_id (, mask)."""
        out = {name: self._g[name][i] for name in ("K", "R", "T", "D", "D_conf", "frame_ids")}
        out["image"] = self._g["images"][i]
        out["frame_id"] = int(out.pop("frame_ids"))
        if self.has_masks:
            out["mask"] = self._g["masks"][i]
        return out

    def poses(self) -> dict:
        """All cameras at once: K (N,3,3), R (N,3,3), T (N,3), frame_ids (N,)."""
        return {name: self._g[name][...] for name in ("K", "R", "T", "frame_ids")}


def open_store(path, storage_options: dict | None = None) -> Store:
    """Open a store (local path or fsspec URL) for reading, refusing one that is missing,
    incomplete or of another schema. ``storage_options`` go to fsspec (URLs only).

    Raises:
        StoreError naming the store and what is wrong.
    """
    if is_url(path):
        import fsspec  # a dependency of zarr's FsspecStore; only needed for URLs

        opts = dict(storage_options or {})
        fs, fs_path = fsspec.core.url_to_fs(path, **opts)
        if not fs.exists(fs_path):
            raise StoreError(f"{path}: store does not exist")
        target, kwargs = path, {"storage_options": opts}
    else:
        path = Path(path)
        if not path.exists():
            raise StoreError(f"{path}: store does not exist")
        target, kwargs = str(path), {}
    try:
        g = zarr.open_group(target, mode="r", **kwargs)
    except Exception as e:  # zarr raises several types for a non-store folder
        raise StoreError(f"{path}: not a Zarr store ({e})") from e
    attrs = dict(g.attrs)
    if not attrs.get("complete", False):
        raise StoreError(f"{path}: store is incomplete (its writer did not finish); rerun the rule "
                         "that produces it")
    if attrs.get("schema_version") != SCHEMA_VERSION:
        raise StoreError(f"{path}: schema_version {attrs.get('schema_version')!r}, expected "
                         f"{SCHEMA_VERSION}")
    for name in _ARRAYS:
        if name not in g:
            raise StoreError(f"{path}: array {name!r} missing")
        a = g[name]
        if a.nchunks_initialized != a.nchunks:
            raise StoreError(f"{path}: array {name!r} has {a.nchunks_initialized} of {a.nchunks} chunks "
                             "written (incomplete store); rerun the rule that produces it")
    return Store(path, g)


def read_store(path, storage_options: dict | None = None) -> SequenceData:
    """Load a whole store (local path or fsspec URL) into memory as :class:`SequenceData`."""
    s = open_store(path, storage_options)
    a = s.attrs
    return SequenceData(
        K=s["K"][...], R=s["R"][...], T=s["T"][...], D=s["D"][...], D_conf=s["D_conf"][...],
        images=s["images"][...], frame_ids=s["frame_ids"][...],
        category=a["category"], sequence=a["sequence"], source=a["source"], units=a["units"],
        quality=a.get("quality", {}), masks=s["masks"][...] if s.has_masks else None,
    )


def replace(data: SequenceData, **changes) -> SequenceData:
    """A copy of ``data`` with some fields changed (``dataclasses.replace``)."""
    return dataclasses.replace(data, **changes)
