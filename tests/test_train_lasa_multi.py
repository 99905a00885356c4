"""The multi-task pipeline and CLI: a tiny run's loss falls, outputs (Fréchet recomputed by an oracle),
resumption, the workdir rule, typed errors and exit 2, the sweep's plan."""

import dataclasses
import json

import jax
import numpy as np
import pytest

from esl_mjx.errors import WorkdirError
from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.training import init_train_state
from esl_mjx.multitask import model as mt
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.pipeline import train_and_evaluate
from esl_mjx.multitask.sweep import plan
from frechet_reference import frechet_reference
from train import lasa_multi

TINY = dict(d_model=16, heads=2, depth=1, widths=(4, 8), image_size=16)
TINY_RUN = dict(hidden=8, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                evaluation=EvaluationConfig(noise_scales=(0.0,), latency_repeats=2))


def tiny(model: str, heldout: bool = True, demos_per_step: int = 1, **run) -> MultiTaskConfig:
    return MultiTaskConfig(shapes=("C", "L"), run=RunConfig(model=model, **{**TINY_RUN, **run}), heldout=heldout,
                           demos_per_step=demos_per_step, **TINY)


def test_tiny_training_loss_falls_2_5_fold():
    cfg = tiny("esl", demos_per_step=2, optimiser=OptimiserConfig(steps=200, decay_steps=190))
    data = mtt.prepare_data(cfg)
    g, tr, fx = mt.init_multitask(cfg)
    state = init_train_state(cfg.run, tr)
    step = jax.jit(mtt.make_train_step(g, cfg))
    losses = []
    for _ in range(cfg.run.optimiser.steps):
        state, loss = step(state, fx, data.inputs, data.targets, data.images)
        losses.append(float(loss))
    assert int(state.step) == 200
    assert losses[-1] < losses[0] / 2.5, (losses[0], losses[-1])  # measured: 0.586 -> 0.194


def test_cli_writes_outputs_and_resumes(tmp_path):
    cfg = tiny("ff", optimiser=OptimiserConfig(steps=4), checkpoint_every=2)
    m = train_and_evaluate(cfg, tmp_path, log=lambda *a: None)
    stored = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("model", "shapes", "seed", "frechet_mean", "frechet_per_demo", "jerk_mean", "dtw_velocity_mean",
                "latency_ms", "device", "noise_sweep", "per_shape", "heldout_frechet_mean"):
        assert key in stored
    assert np.array(stored["frechet_per_demo"]).shape == (2, 7)
    assert (stored["protocol"], stored["fold"], stored["scored_demos"]) == ("train", None, list(range(7)))
    assert stored["heldout_frechet_per_fold"] is None  # the legacy demo-6 model is no fold of the protocol
    assert set(stored["start_perturbation"]) == {"2.0", "5.0"} and stored["convergence"]["points"] >= 2000
    assert np.array(stored["convergence"]["final_distance_per_demo"]).shape == (2, 7)
    assert stored["per_shape"]["CShape"] == pytest.approx(np.mean(stored["frechet_per_demo"][0]))
    # pushes r 2, 5, 10 after queries 5 and 10 of 21 on every (shape, demo); the math: tests/test_push.py
    assert (stored["push"]["after"], stored["push"]["n_angles"]) == ([5, 10], 8)
    assert sorted(stored["push"]["by"]) == sorted(f"r{r}_q{q}" for r in (2, 5, 10) for q in (5, 10))
    assert all(np.isfinite(v["rho_tail_median"]) and v["rho_tail_median"] >= 0 for v in stored["push"]["by"].values())
    with np.load(tmp_path / "rollouts.npz") as z:
        assert z["pred_CShape"].shape == (7, 1009, 2) and z["demo_LShape"].shape == (7, 1000, 2)
        assert z["heldout_pred_LShape"].shape == (1009, 2)
        # the stored Fréchet, recomputed from the stored drawings by an independent implementation
        # (tests/frechet_reference.py: equal to similaritymeasures', tests/test_metrics.py; ~10x faster)
        oracle = [[frechet_reference(z[f"pred_{s}"][d], z[f"demo_{s}"][d]) for d in range(7)]
                  for s in ("CShape", "LShape")]
        held = [frechet_reference(z[f"heldout_pred_{s}"], z[f"demo_{s}"][6]) for s in ("CShape", "LShape")]
    np.testing.assert_allclose(stored["frechet_per_demo"], oracle, rtol=1e-4)
    assert stored["frechet_mean"] == pytest.approx(np.mean(oracle), rel=1e-4)
    assert stored["heldout_frechet_mean"] == pytest.approx(np.mean(held), rel=1e-4)
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["2", "4"]
    assert sorted(p.name for p in (tmp_path / "checkpoints_heldout").iterdir()) == ["2", "4"]
    assert list((tmp_path / "tb").glob("events.out.tfevents.*"))
    assert MultiTaskConfig.from_dict(json.loads((tmp_path / "config.json").read_text())) == cfg
    logs = []
    again = train_and_evaluate(cfg, tmp_path, log=logs.append)  # resumes at the end
    assert logs.count("resumed from step 4") == 2  # the model and the held-out model
    assert again["frechet_mean"] == pytest.approx(m["frechet_mean"], rel=1e-5)


def test_another_run_is_refused_before_compute_and_free_fields_may_change(tmp_path):
    cfg = tiny("ff")
    stored = cfg.to_dict()
    (tmp_path / "config.json").write_text(json.dumps({**stored, "run": {**stored["run"], "model": "esl"}}))
    with pytest.raises(WorkdirError, match="run.model: 'esl' -> 'ff'"):
        train_and_evaluate(cfg, tmp_path)
    (tmp_path / "config.json").write_text(json.dumps(stored))
    with pytest.raises(WorkdirError, match="d_model: 16 -> 8"):
        train_and_evaluate(dataclasses.replace(cfg, d_model=8), tmp_path)
    with pytest.raises(WorkdirError, match="run.seed: 0 -> 1"):
        train_and_evaluate(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=1)), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"]  # nothing computed, nothing written
    from esl_mjx.multitask.run_dir import prepare_run_dir

    run = cfg.run
    longer = dataclasses.replace(cfg, heldout=False, run=dataclasses.replace(
        run, checkpoint_every=5, optimiser=dataclasses.replace(run.optimiser, steps=30, decay_steps=20),
        evaluation=dataclasses.replace(run.evaluation, noise_scales=(0.0, 1.0), latency_repeats=5)))
    prepare_run_dir(tmp_path, longer)  # training length and evaluation may differ ...
    assert MultiTaskConfig.from_dict(json.loads((tmp_path / "config.json").read_text())) == longer  # ... and are stored


@pytest.mark.parametrize("argv, needle", [
    (["--model", "esl", "--shapes", "S,Q"], "unknown LASA shape 'Q'"),
    (["--model", "esl", "--shapes", "paper", "--seed", "-1"], "seed=-1"),
])
def test_cli_user_errors_exit_2(tmp_path, capsys, argv, needle):
    from esl_mjx.run.cli import run_cli

    assert run_cli(lasa_multi.main, argv + ["--workdir", str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert not (tmp_path / "w").exists() or not any((tmp_path / "w").iterdir())


def test_sweep_plan():
    p = plan("both", [0, 1, 2])
    assert p[:4] == [("paper", "esl", 0), ("paper", "ff", 0), ("paper", "esn", 0), ("paper", "ff_ens", 0)]
    assert [r for r in p if r[0] == "all"] == [("all", m, 0) for m in ("esl", "ff", "esn", "ff_ens")]
    assert len([r for r in p if r[0] == "paper" and r[1] == "esl"]) == 3


def test_sweep_runs_what_is_left_and_starts_ff_ens_from_ff(tmp_path, monkeypatch):
    from esl_mjx.multitask import sweep

    made = []

    def fake_run(cfg, workdir, log):  # stands in for train_and_evaluate: records, writes what a run writes
        if cfg == "boom":
            raise RuntimeError("boom")
        made.append((workdir.name, cfg, sorted(p.name for p in workdir.iterdir()) if workdir.is_dir() else []))
        (workdir / "checkpoints").mkdir(parents=True, exist_ok=True)
        (workdir / "metrics.json").write_text("{}")

    monkeypatch.setattr(sweep, "train_and_evaluate", fake_run)
    (tmp_path / "paper_esl_s0").mkdir()
    (tmp_path / "paper_esl_s0" / "metrics.json").write_text("{}")  # finished: skipped
    asked = []

    def make_config(model, shapes, seed, steps, heldout):
        asked.append((model, shapes, seed, steps, heldout))
        return "boom" if model == "esn" else (model, seed)

    with pytest.raises(RuntimeError, match=r"1 run\(s\) failed: \['paper_esn_s0'\]"):
        sweep.run_plan(tmp_path, "paper", [0, 1], make_config, steps=7, log=lambda *a: None)
    assert [m[0] for m in made] == ["paper_ff_s0", "paper_ff_ens_s0", "paper_esl_s1", "paper_ff_s1"]
    assert made[1][2] == ["checkpoints"]  # FF + ensembling starts from FF's checkpoints
    assert asked[0] == ("ff", "paper", 0, 7, True) and asked[-1] == ("ff", "paper", 1, 7, False)


def test_heldout_sweep_sets_the_protocol_and_copies_every_folds_checkpoints(tmp_path, monkeypatch):
    from esl_mjx.learn.config import ReservoirConfig, RunConfig
    from esl_mjx.multitask import sweep
    from esl_mjx.multitask.config import MultiTaskConfig

    made = []

    def fake_run(cfg, workdir, log):  # writes the layout of an all-folds run
        seen = sorted(str(p.relative_to(workdir)) for p in workdir.rglob("checkpoints")) if workdir.is_dir() else []
        made.append((workdir.name, cfg.run.protocol, cfg.run.fold, cfg.heldout, seen))
        for k in range(7):
            (workdir / "folds" / str(k) / "checkpoints").mkdir(parents=True, exist_ok=True)
        (workdir / "metrics.json").write_text("{}")

    def make_config(model, shapes, seed, steps, heldout):
        return MultiTaskConfig(shapes=("C",), run=RunConfig(model=model, reservoir=ReservoirConfig(n_nodes=64,
                                                                                              connectivity=0.1)),
                               heldout=heldout)

    monkeypatch.setattr(sweep, "train_and_evaluate", fake_run)
    sweep.run_plan(tmp_path, "paper", [0], make_config, log=lambda *a: None, protocol="heldout")
    assert [m[0] for m in made] == [f"paper_{m}_s0_heldout" for m in ("esl", "ff", "esn", "ff_ens")]
    assert all(m[1:4] == ("heldout", None, False) for m in made)
    assert made[3][4] == [f"folds/{k}/checkpoints" for k in range(7)]  # FF + Ens starts from every FF fold
