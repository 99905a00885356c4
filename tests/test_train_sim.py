"""train.sim (esl_mjx.sim.pipeline): resumable end-to-end run, kinematic run, one run layout, one compile per
architecture, sharded == single-device, typed batch error."""

import dataclasses
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from esl_mjx.learn.run_dir import load_policy
from esl_mjx.errors import BatchShardingError, InvalidConfigError
from esl_mjx.sim import pipeline as sim
from esl_mjx.sim.point_writer import PointWriter
from esl_mjx.sim.programs import SimPrograms
from train.configs.sim import default_config

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMALL = dict(n_nodes=64, points=49, batch=4, eval_noise=(0.0, 0.5), eval_points=49, noise=0.1)


@pytest.fixture(scope="module")
def programs():
    """One point writer and its compiled programs for the module (a process's runs share them)."""
    return SimPrograms(PointWriter())


def _events(wd):
    return list((wd / "tb").glob("events.out.tfevents.*"))


def _scalars(path):
    """(tag, step, value) of a TensorBoard event file (TFRecord framing, tensorboardX protos)."""
    import struct

    from tensorboardX.proto import event_pb2

    data, i = pathlib.Path(path).read_bytes(), 0
    while i < len(data):
        (n,) = struct.unpack("<Q", data[i : i + 8])
        ev = event_pb2.Event.FromString(data[i + 12 : i + 12 + n])
        i += 12 + n + 4
        for v in ev.summary.value:
            yield v.tag, ev.step, v.simple_value


def test_end_to_end_run_is_resumable_and_loadable(tmp_path, programs):
    wd = tmp_path / "e2e"
    m = sim.train_and_evaluate(default_config(steps=3, checkpoint_every=3, **SMALL), wd, programs=programs, progress=False)
    assert m["steps"] == 3 and len(m["loss_history"]) == 3 and m["diverged_arms"] == 0
    assert (wd / "checkpoints" / "3").is_dir() and _events(wd)
    m2 = sim.train_and_evaluate(default_config(steps=5, checkpoint_every=3, **SMALL), wd, programs=programs, progress=False)
    assert m2["steps"] == 5 and len(m2["loss_history"]) == 5  # resumed at 3 (history kept), not restarted
    assert m2["loss_history"][:3] == m["loss_history"]
    policy, params, cfg = load_policy(wd)
    assert cfg.model == "esl" and cfg.reservoir.n_nodes == 64
    saved = json.loads((wd / "metrics.json").read_text())
    assert set(saved["eval"]) == {"0", "0.5"} and saved["mode"] == "end_to_end"
    assert saved["loss_history"] == m2["loss_history"]
    assert json.loads((wd / "sim_metrics.json").read_text()) == saved  # the old name: a copy, for now
    stored = json.loads((wd / "config.json").read_text())  # the SimConfig, the policy's RunConfig inside
    assert stored["steps"] == 5 and stored["batch"] == 4 and stored["run"]["reservoir"]["n_nodes"] == 64
    assert stored["run"] == json.loads(json.dumps(default_config(n_nodes=64).run.to_dict()))
    tags = {}
    for f in _events(wd):
        for tag, step, value in _scalars(f):
            tags.setdefault(tag, []).append((step, value))
    assert [s for s, _ in sorted(tags["train/loss"])] == [1, 2, 3, 4, 5]
    np.testing.assert_allclose([v for _, v in sorted(tags["train/loss"])], m2["loss_history"],
                               rtol=1e-6)
    assert "train/arm_steps_per_s" in tags and "train/diverged_arms" in tags


def test_kinematic_then_fine_tune_from_it(tmp_path, programs):
    kin = tmp_path / "kin"
    m = sim.train_and_evaluate(default_config(mode="kinematic", lasa_steps=30, **SMALL), kin, programs=programs,
                               progress=False)
    assert m["mode"] == "kinematic" and m["steps"] == 30
    # One layout: the sim's config and scores on top, the LASA training a complete LASA run in lasa/.
    assert json.loads((kin / "metrics.json").read_text())["eval"] == json.loads(json.dumps(m["eval"]))
    lasa_metrics = json.loads((kin / "lasa" / "metrics.json").read_text())
    assert lasa_metrics["steps"] == 30 and m["lasa_frechet"] == lasa_metrics["frechet_mean"]
    assert (kin / "lasa" / "checkpoints" / "30").is_dir() and not (kin / "checkpoints").exists()
    assert json.loads((kin / "config.json").read_text())["run"] == json.loads((kin / "lasa" / "config.json").read_text())
    _, p_kin, _ = load_policy(kin)
    _, p_sub, _ = load_policy(kin / "lasa")  # the sim run reads as its LASA sub-run's policy
    for a, b in zip(__import__("jax").tree.leaves(p_kin), __import__("jax").tree.leaves(p_sub)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    e2e = tmp_path / "e2e"
    # select_best=False: the final parameters (with selection, step 0 = these very weights may win)
    sim.train_and_evaluate(default_config(steps=2, init_run=str(kin), select_best=False, **SMALL), e2e, programs=programs,
                           progress=False)
    _, p_e2e, _ = load_policy(e2e)
    a, b = (np.concatenate([np.ravel(x) for x in __import__("jax").tree.leaves(p["trainable"])])
            for p in (p_kin, p_e2e))
    assert 0 < np.abs(a - b).max() < 0.05  # fine-tuned from the kinematic weights, by small steps
    # --train embed: f_θ moves, g_θ is the kinematic readout bit for bit, and the run (whose optimiser
    # state is multi_transform's, not the LASA one's) still loads and resumes.
    emb = tmp_path / "e2e_embed"
    cfg = default_config(steps=2, init_run=str(kin), select_best=False, train_modules=("embed",), **SMALL)
    sim.train_and_evaluate(cfg, emb, programs=programs, progress=False)
    _, p_emb, _ = load_policy(emb)
    for name, moved in (("embed", True), ("readout", False)):
        d = max(float(np.abs(np.asarray(x) - np.asarray(y)).max()) for x, y in
                zip(__import__("jax").tree.leaves(p_emb["trainable"][name]),
                    __import__("jax").tree.leaves(p_kin["trainable"][name])))
        assert (d > 0) == moved, (name, d)
    m3 = sim.train_and_evaluate(dataclasses.replace(cfg, steps=3), emb, programs=programs, progress=False)
    assert m3["steps"] == 3 and len(m3["loss_history"]) == 3
    with pytest.raises(InvalidConfigError, match="train_modules.*'bogus'"):
        dataclasses.replace(cfg, train_modules=("bogus",))
    with pytest.raises(InvalidConfigError, match="train_modules.*'embed'.*model 'esn'"):
        default_config(model="esn", train_modules=("embed",))
    with pytest.raises(InvalidConfigError, match="mode"):
        default_config(mode="bogus")
    # The cosine decays to a tenth of the peak unless told otherwise, and never upwards.
    assert default_config(lr_peak=3e-6).lr_floor == pytest.approx(3e-7)
    assert default_config(lr_peak=3e-6, lr_end=1e-6).lr_floor == 1e-6
    with pytest.raises(InvalidConfigError, match="lr_end"):
        default_config(lr_peak=3e-6, lr_end=1e-5)


_SHARDED = r"""
import sys; sys.path.insert(0, sys.argv[1])
import jax, jax.numpy as jnp, numpy as np
from point_writer import tiny_sim_setup
from esl_mjx.sim import training as sim_training
from esl_mjx.sim.data_parallel import make_mesh, replicate, shard_batch, check_batch
from esl_mjx.errors import BatchShardingError
assert len(jax.devices()) == 4, jax.devices()
demos, params, env, st = tiny_sim_setup()
f = jax.jit(sim_training.loss_fn, static_argnames="setup")
batch = sim_training.make_batch(demos, 8, 97, jax.random.key(0))
out = []
for mesh in (make_mesh(jax.devices()[:1]), make_mesh()):
    b = shard_batch(batch, mesh)
    loss, g, m = f(replicate(params["trainable"], mesh), replicate(params, mesh), replicate(env.params(0.1), mesh), b, setup=st)
    out.append((float(loss), np.concatenate([np.ravel(x) for x in jax.tree.leaves(g)])))
    print("shards", len(b.start.sharding.device_set))
np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-5)
np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-4, atol=1e-7)
try:
    check_batch(6, make_mesh()); print("no error")
except BatchShardingError as e:
    print("typed:", e)
print("loss", out[0][0], out[1][0])
"""


def test_sharded_loss_equals_single_device_on_4_cpu_devices():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4 --xla_cpu_use_fusion_emitters=false",
               JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", _SHARDED, str(ROOT / "tests")], env=env, capture_output=True,
                       text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "shards 1" in r.stdout and "shards 4" in r.stdout
    assert "typed: batch 6 is not a positive multiple of the 4 devices" in r.stdout


def test_batch_not_divisible_is_refused_before_compute(tmp_path):
    from esl_mjx.sim.data_parallel import check_batch, make_mesh

    mesh = make_mesh()
    with pytest.raises(BatchShardingError, match="batch 0"):
        check_batch(0, mesh)
    r = subprocess.run([sys.executable, "-m", "train.sim", "--shape", "S", "--mode", "end_to_end", "--seed", "0,1",
                        "--workdir", str(tmp_path / "x")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2 and "{seed}" in r.stderr


def test_deadline_stops_after_a_checkpoint_and_the_rerun_finishes(tmp_path, programs):
    # --deadline in the past: one step (the compiling one) runs, then a checkpoint at step 1 -- which
    # the schedule (checkpoint_every=1) already wrote, so it must not be written twice -- and the
    # rerun without a deadline resumes there and reaches the configured steps with the same history.
    import time

    small = dict(SMALL, eval_noise=(0.0,), checkpoint_every=1)
    ref = sim.train_and_evaluate(default_config(steps=3, **small), tmp_path / "ref", programs=programs, progress=False)
    wd = tmp_path / "cut"
    cut = sim.train_and_evaluate(default_config(steps=3, deadline=time.time() - 1.0, **small), wd, programs=programs,
                                 progress=False)
    assert cut["steps"] == 1 and len(cut["loss_history"]) == 1
    done = sim.train_and_evaluate(default_config(steps=3, **small), wd, programs=programs, progress=False)
    assert done["steps"] == 3
    np.testing.assert_allclose(done["loss_history"], ref["loss_history"], rtol=1e-6)
    with pytest.raises(InvalidConfigError, match="time_budget"):
        default_config(time_budget=0.0)


def test_selection_on_a_fixed_validation_batch(tmp_path, programs):
    """select_batch: candidates every select_every steps, each scored on the same fixed batch; the
    kept parameters reproduce the recorded validation loss when rescored independently."""
    import jax

    from esl_mjx.data import lasa
    from esl_mjx.sim import training as sim_training
    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.learn.training import make_optimizer

    env = programs.writer
    wd = tmp_path / "sel"
    cfg = default_config(steps=6, checkpoint_every=3, select_batch=5, select_every=2, lr_peak=3e-3, **SMALL)
    m = sim.train_and_evaluate(cfg, wd, programs=programs, progress=False)
    assert m["selected"]["step"] in (0, 2, 4)
    policy, params, rcfg = load_policy(wd)  # the kept (best_checkpoint) parameters
    data = lasa.load("S")
    batch = sim_training.make_batch(data.pos, 5, cfg.points, jax.random.fold_in(jax.random.key(cfg.seed), 99))
    setup = sim_training.SimSetup(policy, env, make_optimizer(rcfg), sim_queries(cfg.points, policy.stride), True)
    loss, vm = sim_training.batch_loss(params["trainable"], params, env.params(qpos_noise=cfg.noise), batch, setup)
    np.testing.assert_allclose(float(loss), m["selected"]["loss"], rtol=1e-5)
    assert int(vm["valid_arms"]) == 5
    with pytest.raises(InvalidConfigError, match="select_batch=-1"):
        default_config(select_batch=-1)


def test_runs_of_one_architecture_share_one_compile(tmp_path, programs):
    """A second run on the same SimPrograms (another workdir, another training noise) compiles no train
    step and no closed loop; on fresh programs both compile again (the compile the CLI's seeds share)."""
    from compile_log import compile_log

    cfg = default_config(steps=1, **dict(SMALL, eval_noise=(0.0,)))
    sim.train_and_evaluate(cfg, tmp_path / "a", programs=programs, progress=False)

    def big(compiles):  # the train step, the evaluation's closed loop and its scores (not small eager ops)
        names = [c.split("jit(", 1)[1].split(")", 1)[0] for c in compiles if "jit(" in c]
        return sorted(n for n in names if n in ("train_step", "one", "_scores"))

    with compile_log() as shared:
        sim.train_and_evaluate(dataclasses.replace(cfg, noise=0.2), tmp_path / "b", programs=programs,
                               progress=False)
    with compile_log() as fresh:
        sim.train_and_evaluate(cfg, tmp_path / "c", programs=SimPrograms(programs.writer), progress=False)
    assert big(shared) == [] and big(fresh) == ["_scores", "one", "train_step"], (shared, fresh)
