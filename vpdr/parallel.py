"""Parallel map over the independent pieces of one stage (frames, test images), through dask.

:func:`map_pieces` runs ``fn`` on every item and returns the results in the items' order, so a
stage that combines them in that order gives the same (bitwise) output with 1 or many workers.

- ``workers <= 1`` and no scheduler address: a plain loop (no dask overhead, easiest to debug).
- ``workers > 1``: ``dask.delayed`` pieces computed by dask's local ``threads`` scheduler (default:
  NumPy, OpenCV and SciPy's KD-tree release the GIL) or ``processes`` scheduler, ``workers`` wide.
  Native libraries' own thread pools (OpenCV, OpenMP/BLAS, torch) are held at 1 thread per piece
  meanwhile, so the stage uses ``workers`` cores and not ``workers`` x cores.
- a ``dask.distributed`` scheduler address (``tcp://host:8786``, the stage config's ``scheduler``
  field): the same pieces go to that cluster's workers (needs the ``distributed`` package; ``fn``
  and the items must be picklable, so stages pass top-level functions and per-piece arrays).
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

log = logging.getLogger(__name__)

SCHEDULERS = ("threads", "processes")


@contextlib.contextmanager
def single_threaded_libraries() -> Iterator[None]:
    """Hold OpenCV, torch and the OpenMP/BLAS pools (threadpoolctl) at one thread, then restore.

    Used while several pieces run at once: each piece then takes one core. Libraries that are not
    imported are left alone (importing torch just to limit it would cost a second).
    """
    import sys

    with contextlib.ExitStack() as stack:
        # threadpoolctl first: it restores the OpenMP pool on exit, which torch shares, so it must
        # record the values from before torch is limited
        try:
            from threadpoolctl import threadpool_limits

            stack.enter_context(threadpool_limits(limits=1))
        except ImportError:  # threadpoolctl comes with scikit-learn; without it only cv2/torch are limited
            pass
        cv2 = sys.modules.get("cv2")
        if cv2 is not None:
            stack.callback(cv2.setNumThreads, cv2.getNumThreads())
            cv2.setNumThreads(1)
        torch = sys.modules.get("torch")
        if torch is not None:
            stack.callback(torch.set_num_threads, torch.get_num_threads())
            torch.set_num_threads(1)
        yield


def _run_limited(fn: Callable, item: Any) -> Any:
    # In a process or a distributed worker the parent's limits do not apply: set them per piece.
    with single_threaded_libraries():
        return fn(item)


def map_pieces(fn: Callable[[Any], Any], items: Iterable[Any], workers: int = 1, scheduler: str = "",
               kind: str = "threads", desc: str | None = None) -> list:
    """``[fn(x) for x in items]``, the pieces run in parallel; results in the order of ``items``.

    Args:
        fn: function of one item; it must not depend on the order in which pieces run (no shared
            random generator: draw random numbers before, per item).
        items: the pieces (e.g. frame indices, or per-frame arrays).
        workers: pieces at once on this machine (the rule's ``threads:``); ignored with ``scheduler``.
        scheduler: address of a running ``dask.distributed`` scheduler (e.g. ``tcp://10.0.0.1:8786``),
            or "" for this machine.
        kind: local dask scheduler for ``workers > 1``: ``threads`` or ``processes``.
        desc: progress-bar label (shown when stderr is a terminal; local runs only).

    Returns:
        list of ``fn(item)``, one per item, in order.
    """
    items = list(items)
    if kind not in SCHEDULERS:
        raise ValueError(f"kind: expected one of {SCHEDULERS}, got {kind!r}")
    workers = int(workers)
    if workers < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    if not items:
        return []
    if scheduler:
        return _map_distributed(fn, items, scheduler)
    from vpdr.log import progress

    if workers == 1 or len(items) == 1:
        return [fn(x) for x in progress(items, desc=desc)]

    import dask

    if kind == "processes":
        # each process sets its own limits; fn and the items are sent by (cloud)pickle
        tasks = [dask.delayed(_run_limited, pure=False)(fn, x) for x in items]
        return list(dask.compute(*tasks, scheduler="processes", num_workers=min(workers, len(items))))

    bar = progress(None, total=len(items), desc=desc)
    lock = threading.Lock()

    def piece(x):
        out = fn(x)
        with lock:
            bar.update(1)
        return out

    tasks = [dask.delayed(piece, pure=False)(x) for x in items]
    try:
        with single_threaded_libraries():
            out = dask.compute(*tasks, scheduler="threads", num_workers=min(workers, len(items)))
    finally:
        bar.close()
    return list(out)


def _map_distributed(fn: Callable, items: Sequence, address: str) -> list:
    try:
        from dask.distributed import Client
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(f"scheduler {address!r} is set but the 'distributed' package is not installed "
                          "(pip install distributed), or clear the stage's scheduler field") from e
    log.info("dask: %d pieces on the distributed scheduler %s", len(items), address)
    with Client(address) as client:
        futures = client.map(_run_limited, [fn] * len(items), items, pure=False)
        return client.gather(futures)
