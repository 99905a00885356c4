"""Atomic writes: the final name appears whole or not at all."""

import json

import numpy as np
import pytest

from esl_mjx.run import atomic_write


def test_json_and_npz_round_trip(tmp_path):
    atomic_write.write_json(tmp_path / "m.json", {"x": np.float32(1.5), "a": np.arange(3)})
    assert json.loads((tmp_path / "m.json").read_text()) == {"x": 1.5, "a": [0, 1, 2]}
    atomic_write.write_npz(tmp_path / "r.npz", pred=np.ones((2, 3)))
    np.testing.assert_array_equal(np.load(tmp_path / "r.npz")["pred"], np.ones((2, 3)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "r.npz"]


def test_failure_leaves_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write.atomic_path(target) as tmp:
            tmp.write_text("half-writ")
            raise RuntimeError("crash mid-write")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]
    with pytest.raises(TypeError):
        atomic_write.write_json(tmp_path / "bad.json", {"f": object()})
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_permissions_follow_the_umask(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        atomic_write.write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
