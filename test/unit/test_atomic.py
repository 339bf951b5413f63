"""Atomic writes: readers see the old file or the whole new one, and writers sharing a cache
(two trainings filling one data set's cache at once) never collide on a temporary name."""

import multiprocessing as mp

import numpy as np
import pytest

from ego_pose_ros.atomic import save_arrays_atomic, write_text_atomic


def _write_many(path: str, value: int, times: int) -> None:
    for _ in range(times):
        save_arrays_atomic(path, {"x": np.full(200_000, value)}, compressed=True)


def test_processes_writing_one_cache_file_at_once_never_fail(tmp_path):
    path = tmp_path / "take_0000.npz"
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_write_many, args=(str(path), v, 30)) for v in (1, 2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    with np.load(path) as z:
        assert set(np.unique(z["x"])) <= {1, 2} and len(np.unique(z["x"])) == 1
    assert [f.name for f in tmp_path.iterdir()] == ["take_0000.npz"]


def test_npy_round_trip_and_a_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "take.flow.npy"
    save_arrays_atomic(path, {"": np.arange(6.0).reshape(2, 3)})
    np.testing.assert_array_equal(np.load(path), np.arange(6.0).reshape(2, 3))
    with pytest.raises(KeyError):
        save_arrays_atomic(path, {"flow": np.zeros(3)})  # a .npy holds the array under ""
    np.testing.assert_array_equal(np.load(path), np.arange(6.0).reshape(2, 3))
    assert [f.name for f in tmp_path.iterdir()] == ["take.flow.npy"]


def test_text_is_replaced_whole(tmp_path):
    path = tmp_path / "a.json"
    write_text_atomic(path, "{}")
    write_text_atomic(path, '{"a": 1}')
    assert path.read_text() == '{"a": 1}'
    assert [f.name for f in tmp_path.iterdir()] == ["a.json"]
