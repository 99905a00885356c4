"""The multi-task CLI: a tiny run's loss falls, outputs and resumption, typed errors and exit 2."""

import json

import jax
import numpy as np
import pytest

from esl_mjx.multitask import model as mt
from esl_mjx.multitask import training as mtt
from esl_mjx.errors import ArchitectureMismatchError
from esl_mjx.multitask.config import MultiTaskConfig
from train import lasa_multi
from train.lasa_multi_sweep import plan

TINY = dict(d_model=16, heads=2, depth=1, widths=(4, 8), image_size=16, hidden=8, noise_scales=(0.0,),
            latency_repeats=2, overrides=(("n_nodes", 64), ("connectivity", 0.1)))


def test_tiny_training_loss_falls_2_5_fold():
    cfg = MultiTaskConfig(model="esl", shapes=("C", "L"), steps=200, demos_per_step=2, **TINY)
    data = mtt.prepare_data(cfg)
    g, tr, fx = mt.init_multitask(cfg)
    state = mtt.init_train_state(cfg.run_config(), tr)
    step = jax.jit(mtt.make_train_step(g, cfg, 2))
    losses = []
    for _ in range(cfg.steps):
        state, loss = step(state, fx, data.inputs, data.targets, data.images)
        losses.append(float(loss))
    assert losses[-1] < losses[0] / 2.5, (losses[0], losses[-1])  # measured: 0.586 -> 0.194


def test_cli_writes_outputs_and_resumes(tmp_path, capsys):
    cfg = MultiTaskConfig(model="ff", shapes=("C", "L"), steps=4, checkpoint_every=2, heldout=True, **TINY)
    m = lasa_multi.train_and_evaluate(cfg, tmp_path, log=lambda *a: None)
    stored = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("model", "shapes", "seed", "frechet_mean", "frechet_per_demo", "jerk_mean", "dtw_velocity_mean",
                "latency_ms", "device", "noise_sweep", "per_shape", "heldout_frechet_mean"):
        assert key in stored
    assert np.array(stored["frechet_per_demo"]).shape == (2, 7)
    assert stored["per_shape"]["CShape"] == pytest.approx(np.mean(stored["frechet_per_demo"][0]))
    with np.load(tmp_path / "rollouts.npz") as z:
        assert z["pred_CShape"].shape == (7, 1009, 2) and z["demo_LShape"].shape == (7, 1000, 2)
        assert z["heldout_pred_LShape"].shape == (1009, 2)
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["2", "4"]
    logs = []
    again = lasa_multi.train_and_evaluate(cfg, tmp_path, log=logs.append)  # resumes at the end
    assert "resumed from step 4" in logs
    assert again["frechet_mean"] == pytest.approx(m["frechet_mean"], rel=1e-5)


def test_other_architecture_is_refused_before_compute(tmp_path):
    cfg = MultiTaskConfig(model="ff", shapes=("C", "L"), **TINY)
    (tmp_path / "config.json").write_text(json.dumps({**cfg.to_dict(), "model": "esl"}))
    with pytest.raises(ArchitectureMismatchError, match="model='esl' there"):
        lasa_multi.train_and_evaluate(cfg, tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({**cfg.to_dict(), "model": "ff_ens"}))
    other = MultiTaskConfig(model="ff", shapes=("C", "L"), **{**TINY, "d_model": 8})
    with pytest.raises(ArchitectureMismatchError, match="d_model=16 there, 8 asked"):
        lasa_multi.train_and_evaluate(other, tmp_path)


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
