"""Multi-task checkpoints through the one CheckpointStore: a damaged newest checkpoint is set aside and
the run resumes from the older one, a checkpoint saved on another device restores here, and a run
directory of the layout before (flat config.json, ``ckpt/``) still resumes."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import jax
import numpy as np
import pytest

from esl_mjx.learn.training import init_train_state
from esl_mjx.multitask import model as mt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.pipeline import train_and_evaluate
from esl_mjx.run.checkpoint_store import CheckpointStore

ROOT = pathlib.Path(__file__).resolve().parents[1]
# A tiny FF run in the flat layout of older runs' config.json (steps 4 < 2010: decay over max(1, 4 - 10) steps).
FLAT = {"model": "ff", "shapes": ["CShape", "LShape"], "seed": 0, "steps": 4, "checkpoint_every": 2,
        "heldout": False, "d_model": 16, "heads": 2, "depth": 1, "widths": [4, 8], "image_size": 16, "hidden": 8,
        "noise_scales": [0.0], "latency_repeats": 1, "overrides": [["n_nodes", 64], ["connectivity", 0.1]]}
CFG = MultiTaskConfig.from_dict(FLAT)


def _quiet(*_):
    pass


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    wd = tmp_path_factory.mktemp("multi") / "ref"
    return wd, train_and_evaluate(CFG, wd, log=_quiet)


def _same(a: dict, b: dict) -> None:
    np.testing.assert_allclose(a["frechet_per_demo"], b["frechet_per_demo"], rtol=1e-5)
    assert a["noise_sweep"] == pytest.approx(b["noise_sweep"], rel=1e-5)
    assert a["jerk_mean"] == pytest.approx(b["jerk_mean"], rel=1e-5)


def _state_template():
    _, trainable, _ = mt.init_multitask(CFG)
    return init_train_state(CFG.run, trainable)


def test_damaged_newest_checkpoint_is_set_aside_and_the_run_resumes_from_the_older(ref, tmp_path, capfd):
    ref_wd, ref_m = ref
    wd = tmp_path / "dmg"
    shutil.copytree(ref_wd, wd)
    (wd / "metrics.json").unlink()
    files = sorted((f for f in (wd / "checkpoints" / "4").rglob("*") if f.is_file()), key=lambda f: f.stat().st_size)
    os.truncate(files[-1], 100)  # the largest array file of the newest checkpoint
    logs = []
    m = train_and_evaluate(CFG, wd, log=logs.append)
    assert "checkpoint 4 is unreadable" in capfd.readouterr().err
    assert "resumed from step 2" in logs and "step 4/4" in " ".join(logs)  # steps 3-4 trained again
    assert (wd / "corrupt_checkpoints" / "4").is_dir()
    assert sorted(p.name for p in (wd / "checkpoints").iterdir()) == ["2", "4"]
    _same(m, ref_m)


_SAVE_ON_ANOTHER_DEVICE = """
import sys, jax, numpy as np
from esl_mjx.run.checkpoint_store import CheckpointStore
dev = jax.devices()[3]  # a device the restoring process does not have, as a GPU run's cuda:0
with np.load(sys.argv[1]) as z:
    leaves = [jax.device_put(z[k], dev) for k in sorted(z.files)]
assert all(x.sharding.device_set == {dev} for x in leaves)
store = CheckpointStore(sys.argv[2]); store.save(4, leaves); store.close()
"""


def test_checkpoint_saved_on_another_device_resumes_here(ref, tmp_path):
    ref_wd, ref_m = ref
    store = CheckpointStore(ref_wd)
    leaves = jax.tree.leaves(store.restore(_state_template(), 4))
    store.close()
    np.savez(tmp_path / "leaves.npz", **{f"{i:05d}": np.asarray(x) for i, x in enumerate(leaves)})
    wd = tmp_path / "moved"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", _SAVE_ON_ANOTHER_DEVICE, str(tmp_path / "leaves.npz"), str(wd)],
                   env=env, check=True, cwd=ROOT)
    assert len(jax.devices()) < 4
    shutil.copy(ref_wd / "config.json", wd / "config.json")
    logs = []
    m = train_and_evaluate(CFG, wd, log=logs.append)
    assert "resumed from step 4" in logs
    _same(m, ref_m)


def test_run_directory_of_the_old_layout_resumes(ref, tmp_path, capfd):
    """Flat config.json and orbax ``StandardCheckpointer`` folders ``ckpt/<step>`` ({"00000": leaf, ...})."""
    import orbax.checkpoint as ocp

    ref_wd, ref_m = ref
    store = CheckpointStore(ref_wd)
    leaves = jax.tree.leaves(store.restore(_state_template(), 4))
    store.close()
    wd = tmp_path / "old"
    wd.mkdir()
    (wd / "config.json").write_text(json.dumps(FLAT))
    ckpt = ocp.StandardCheckpointer()
    ckpt.save((wd / "ckpt" / "4").absolute(), {f"{i:05d}": np.asarray(x) for i, x in enumerate(leaves)})
    ckpt.wait_until_finished()
    logs = []
    m = train_and_evaluate(CFG, wd, log=logs.append)
    assert "deprecated: " in capfd.readouterr().err and "resumed from step 4" in logs
    assert (wd / "checkpoints" / "4").is_dir() and (wd / "ckpt" / "4").is_dir()  # copied, the old one kept
    assert "run" in json.loads((wd / "config.json").read_text())  # rewritten in the nested layout
    _same(m, ref_m)
