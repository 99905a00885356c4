"""CLI error paths (no compute) and a tiny end-to-end run: outputs, resume, load_policy."""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest
import similaritymeasures

from esl_mjx.learn.run_dir import load_policy
from esl_mjx.errors import ArchitectureMismatchError, WorkdirError
from esl_mjx.learn.pipeline import train_and_evaluate
from esl_mjx.learn.rollout import rollout
from esl_mjx.learn.config import (DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig,
                                  RunConfig)
from train.lasa import main

TINY = dict(hidden=8, checkpoint_every=2, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
            optimiser=OptimiserConfig(steps=4),
            evaluation=EvaluationConfig(noise_scales=(0.0, 1.0), noise_repeats=1, latency_repeats=2))


@pytest.mark.parametrize("argv", [
    ["--model", "lstm", "--shape", "S", "--workdir", "x"],
    ["--model", "esl", "--shape", "Q", "--workdir", "{tmp}/a"],
    ["--model", "esl", "--shape", "S", "--seed", "-1", "--workdir", "{tmp}/b"],
    ["--model", "esl", "--shape", "S", "--steps", "-5", "--workdir", "{tmp}/c"],
    ["--model", "esl", "--shape", "S", "--workdir", "/proc/no_such_dir/x"],
])
def test_cli_user_errors_exit_nonzero_one_line(argv, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err.strip()
    assert rc != 0 and err.startswith("error:") and len(err.splitlines()) == 1


def test_tiny_run_outputs_resume_and_load(tmp_path):
    cfg = RunConfig(model="esl", shape="LShape", **TINY)
    m = train_and_evaluate(cfg, tmp_path / "run", progress=False)
    for k in ("model", "shape", "seed", "frechet_mean", "frechet_per_demo", "jerk_mean", "dtw_velocity_mean",
              "latency_ms", "device", "noise_sweep"):
        assert k in m
    assert set(m["noise_sweep"]) == {"0.0", "1.0"} and len(m["frechet_per_demo"]) == 7
    r = np.load(tmp_path / "run" / "rollouts.npz")
    assert r["pred"].shape == (7, 1009, 2) and r["demo"].shape == (7, 1000, 2)
    from esl_mjx.data import lasa

    np.testing.assert_array_equal(r["demo"], lasa.load("LShape").pos)  # the demos the run was scored on
    oracle = [similaritymeasures.frechet_dist(np.float64(p), np.float64(d)) for p, d in zip(r["pred"], r["demo"])]
    np.testing.assert_allclose(m["frechet_per_demo"], oracle, rtol=1e-5)
    assert m["frechet_mean"] == pytest.approx(np.mean(oracle), rel=1e-5)
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["steps"] == 4
    # pushes r 2, 5, 10 after the quarter and half queries: the pipeline's are the library's on the saved policy
    from esl_mjx.learn.push import push_metrics
    from esl_mjx.learn.run_dir import load_policy

    policy, params, _ = load_policy(tmp_path / "run")
    ref = push_metrics(policy, params, lasa.load("LShape").pos, (2.0, 5.0, 10.0), n_angles=8)
    assert len(ref["after"]) == 2
    assert sorted(m["push"]["by"]) == sorted(f"r{r}_q{q}" for r in (2, 5, 10) for q in ref["after"])
    for k, v in ref["by"].items():
        assert m["push"]["by"][k] == pytest.approx(v, rel=1e-5)
    # resume: more steps continue from step 4
    m2 = train_and_evaluate(RunConfig(model="esl", shape="LShape", **(TINY | dict(optimiser=OptimiserConfig(steps=6)))),
                            tmp_path / "run", progress=False)
    assert m2["steps"] == 6
    policy, params, cfg2 = load_policy(tmp_path / "run")
    pred = rollout(policy, params, jnp.asarray(r["demo"][:, 0], jnp.float32), 21)
    assert cfg2.optimiser.steps == 6 and pred.shape == (7, 1009, 2)
    with pytest.raises(ArchitectureMismatchError):
        load_policy(tmp_path / "run", expect_model="esn")
    with pytest.raises(WorkdirError):  # another config in the same workdir
        train_and_evaluate(RunConfig(model="ff", shape="LShape", **TINY), tmp_path / "run", progress=False)


def test_warm_start_run_records_the_picked_ridge(tmp_path):
    cfg = RunConfig(model="esl", shape="LShape",
                    readout=ReadoutConfig(kind="linear+mlp", warm_start=True, warm_ridges=(1e-6, 10.0)),
                    data=DataConfig(window_stride=48, n_windows=21),
                    **(TINY | dict(optimiser=OptimiserConfig(steps=2, lr_peak=1e-6))))
    m = train_and_evaluate(cfg, tmp_path / "run", progress=False)
    ws = json.loads((tmp_path / "run" / "warm_start.json").read_text())
    assert set(ws["by_ridge"]) == {"1e-06", "10.0"}
    picked = ws["by_ridge"][str(ws["ridge"])]
    assert ws["score"] == min(v["score"] for v in ws["by_ridge"].values()) == picked["score"]
    assert ws["score"] == picked["frechet_mean"] == ws["frechet_mean"]  # default score: the clean drawing
    assert m["warm_start_frechet"] == ws["frechet_mean"] and m["warm_start_ridge"] == ws["ridge"]
    t = ws["seconds"]  # one fit of both λ on the training demos, timed inside the selection
    assert t["fits"] == 1 and 0 < t["ridge_fits"] < t["selection"] <= m["train_seconds"]
    # scored with feedback noise too: the score is the mean Fréchet over the scales
    cfg_n = dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, warm_score_noise=(0.0, 2.0)))
    train_and_evaluate(cfg_n, tmp_path / "run_noise", progress=False)
    wn = json.loads((tmp_path / "run_noise" / "warm_start.json").read_text())
    for v in wn["by_ridge"].values():
        assert v["score"] == pytest.approx((v["noise_sweep"]["0.0"] + v["noise_sweep"]["2.0"]) / 2)
        assert v["noise_sweep"]["0.0"] == pytest.approx(v["frechet_mean"], rel=1e-5)
    assert wn["score"] == min(v["score"] for v in wn["by_ridge"].values())
    with pytest.raises(Exception, match="warm_score_noise"):
        dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, warm_score_noise=()))
    with pytest.raises(Exception):  # warm start needs the linear path
        RunConfig(model="esl", readout=ReadoutConfig(warm_start=True))
