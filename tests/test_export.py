"""eval.export (esl_mjx.learn.export): the jax.export artifact of a run's query step redraws the run's
own drawings (rollouts.npz) with jax and numpy alone; a run without a checkpoint is refused, nothing written."""

import json
import pathlib
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.learn.run_dir import load_policy, prepare_run_dir
from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.pipeline import train_and_evaluate
from esl_mjx.models.reservoir import set_matvec_backend
from eval import export_check
from eval.export import main
from eval.export_check import load_example as _example  # examples/redraw_exported.py, by path

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = dict(hidden=8, checkpoint_every=2, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
            optimiser=OptimiserConfig(steps=2),
            evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1, start_radii=()))
RUNS = {"esl": dict(model="esl", readout=ReadoutConfig(kind="linear+mlp", warm_start=True, ridge=1e-3)),
        "ff_ens": dict(model="ff_ens")}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Tiny trained runs, drawn with the gather kernel the artifact holds: the native CPU kernel sums a
    row in another order, which the closed loop can carry past 1e-5 on a 64-node reservoir."""
    old = set_matvec_backend("gather")
    try:
        out = {}
        for name, kw in RUNS.items():
            wd = tmp_path_factory.mktemp(name)
            train_and_evaluate(RunConfig(shape="Sshape", **TINY, **kw), wd, progress=False)
            out[name] = wd
        return out
    finally:
        set_matvec_backend(old)


@pytest.mark.parametrize("name", sorted(RUNS))
def test_artifact_redraws_the_runs_drawings(runs, name, tmp_path, capsys):
    wd, art = runs[name], tmp_path / "policy.jaxexport"
    assert main(["--run", str(wd), "--out", str(art), "--batch", "7"]) == 0
    assert "wrote" in capsys.readouterr().out
    ex = _example()
    exported = ex.load(str(art))
    stride = 48 if name == "esl" else 24
    assert set(exported.platforms) == {"cpu", "cuda"}
    assert tuple(exported.out_avals[0].shape) == (7, stride, 2)
    state_shapes = [tuple(a.shape) for a in exported.in_avals[1:]]
    assert state_shapes == ([(7, 64)] if name == "esl" else [(7, 0), (7, 2, 48, 2), (7, 2)])
    with np.load(wd / "rollouts.npz") as r:
        pred, demo = r["pred"], r["demo"]
    drawn = ex.redraw(exported, demo[:, 0], (pred.shape[1] - 1) // stride)
    assert drawn.shape == pred.shape == (7, 1 + 21 * 48, 2)
    assert np.abs(drawn - pred).max() <= 1e-5  # measured: 0.0 (the same rounding as the run's own drawing)


def test_batch_one_step_matches_the_policy_and_the_example_is_standalone(runs, tmp_path):
    wd, art = runs["esl"], tmp_path / "one.jaxexport"
    assert main(["--run", str(wd), "--out", str(art), "--platforms", "cpu"]) == 0
    exported = _example().load(str(art))
    policy, params, _ = load_policy(wd)
    with np.load(wd / "rollouts.npz") as r:
        start, pred = r["demo"][:1, 0], r["pred"]
    old = set_matvec_backend("gather")
    try:  # one query and its next state, against the library's policy_step (the reference)
        carry, chunk = policy.policy_step(params, policy.init_carry(params, (1,)), jnp.asarray(start))
    finally:
        set_matvec_backend(old)
    points, state = exported.call(start, (np.zeros((1, 64), np.float32),))
    np.testing.assert_allclose(np.asarray(points), np.asarray(chunk), atol=1e-5)
    np.testing.assert_allclose(np.asarray(state[0]), np.asarray(carry), atol=1e-6)
    # The example as a user runs it: a fresh interpreter that never imports esl_mjx or flax.
    code = ("import runpy, sys\nart, roll = sys.argv[1:3]\nsys.argv = ['redraw', '--artifact', art, '--rollouts', roll]\n"
            "try:\n    runpy.run_path('examples/redraw_exported.py', run_name='__main__')\n"
            "except SystemExit as e:\n    assert not e.code\n"
            "print('LOADED', sorted(m for m in ('esl_mjx', 'flax', 'optax') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code, str(art), str(wd / "rollouts.npz")], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    assert "LOADED []" in out
    diff = float(out.split("max |redrawn - pred| = ")[1].split()[0])
    assert diff <= 1e-3 and pred.shape[1] == 1009  # batch 1 rounds otherwise than the batch-7 drawing: measured 5.8e-5


def test_run_without_checkpoint_is_refused_and_nothing_written(tmp_path, capsys):
    wd = prepare_run_dir(tmp_path / "untrained", RunConfig(shape="Sshape", **TINY))
    before = sorted(p.name for p in wd.iterdir())
    out = tmp_path / "p.jaxexport"
    assert main(["--run", str(wd), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and str(wd) in err[0] and "checkpoint" in err[0]
    assert not out.exists() and sorted(p.name for p in wd.iterdir()) == before == ["config.json"]
    assert main(["--run", str(tmp_path / "nowhere"), "--out", str(out)]) == 2  # no config.json at all
    assert "nowhere" in capsys.readouterr().err and not out.exists()
    json.loads((wd / "config.json").read_text())  # untouched


def test_export_check_records_what_the_example_redraws(runs, tmp_path, capsys):
    wd, rec = runs["esl"], tmp_path / "check.json"
    assert export_check.main(["--runs", str(wd), "--batches", "7", "--json", str(rec)]) == 0
    printed = capsys.readouterr().out
    (r,) = json.loads(rec.read_text())["records"]
    assert (r["model"], r["shape"], r["protocol"], r["batch"], r["drawings"]) == ("esl", "Sshape", "train", 7, 7)
    assert r["max_diff"] <= 1e-5  # the same rounding as the run's own drawing (the first test above)
    assert export_check.main(["--data", str(rec)]) == 0 and capsys.readouterr().out == printed
    # bad input: one line naming the value, exit 2, nothing written
    for argv, needle in ((["--runs", str(wd), "--batches", "0"], "'0'"), (["--runs", str(tmp_path)], str(tmp_path))):
        assert export_check.main([*argv, "--json", str(tmp_path / "no.json")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and not (tmp_path / "no.json").exists()
