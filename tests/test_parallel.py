"""vpdr.parallel.map_pieces: order, equality across worker counts and schedulers, thread limits."""

import numpy as np
import pytest

from vpdr.parallel import map_pieces, single_threaded_libraries


def _piece(seed: int) -> np.ndarray:
    # a NumPy/OpenCV-style piece: deterministic per item, independent of the order it runs in
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((60, 60))
    return np.linalg.svd(A @ A.T, compute_uv=False)


def test_results_are_in_item_order_and_equal_for_any_worker_count():
    items = list(range(9))
    ref = [_piece(i) for i in items]
    for workers, kind in [(1, "threads"), (2, "threads"), (3, "threads"), (2, "processes")]:
        out = map_pieces(_piece, items, workers=workers, kind=kind)
        assert len(out) == len(ref)
        for a, b in zip(out, ref, strict=True):
            np.testing.assert_array_equal(a, b)  # bitwise: the order of combination is the items'


def test_pieces_run_with_single_threaded_libraries_and_limits_are_restored():
    import cv2
    import torch

    cv2.setNumThreads(2)
    torch.set_num_threads(2)

    def seen(_):
        return cv2.getNumThreads(), torch.get_num_threads()

    assert set(map_pieces(seen, range(4), workers=2)) == {(1, 1)}
    assert (cv2.getNumThreads(), torch.get_num_threads()) == (2, 2)
    with single_threaded_libraries():
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2


def test_bad_arguments_and_empty_input():
    assert map_pieces(_piece, [], workers=2) == []
    with pytest.raises(ValueError, match="workers"):
        map_pieces(_piece, [1], workers=0)
    with pytest.raises(ValueError, match="kind"):
        map_pieces(_piece, [1], workers=2, kind="mpi")


def test_an_exception_in_a_piece_reaches_the_caller():
    def boom(x):
        if x == 2:
            raise RuntimeError("piece 2 failed")
        return x

    with pytest.raises(RuntimeError, match="piece 2"):
        map_pieces(boom, range(4), workers=2)


def test_a_distributed_scheduler_address_runs_the_pieces_there():
    distributed = pytest.importorskip("distributed", reason="the 'distributed' package is not installed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        out = map_pieces(_piece, range(4), scheduler=cluster.scheduler_address)
    for a, i in zip(out, range(4), strict=True):
        np.testing.assert_array_equal(a, _piece(i))
