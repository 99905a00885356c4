"""Both protocols in the multi-task pipeline: a held-out fold scores its demo of every shape and never
sees it, all 7 folds are the mean of their folds, and the two dynamics probes on (S, D) demos.

References: the scored drawings are rescored by ``similaritymeasures`` (the field's oracle); "never
trained on" is checked by replacing the held-out demo with garbage after its start point and getting
the same drawing bit for bit; the probes against a policy whose drawing is known in closed form and
against the single-task probes on the same drawings.
"""

import dataclasses
import json
import shutil

import numpy as np
import pytest
import similaritymeasures

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn import evaluation as single
from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.multitask import evaluation as mte
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.pipeline import train_and_evaluate
from esl_mjx.run.run_dir import read_npz
from train.configs.multitask import default_config
from closed_form_policies import glide, tamper_demo

TINY = dict(d_model=16, heads=2, depth=1, widths=(4, 8), image_size=16)
TINY_RUN = dict(hidden=8, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                optimiser=OptimiserConfig(steps=2, warmup_steps=1, decay_steps=1),
                evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1, start_radii=(2.0,),
                                            start_angles=2, push_radii=(5.0,), push_angles=2))
SHAPES = ("CShape", "LShape")


def tiny(model: str = "ff", **run) -> MultiTaskConfig:
    return MultiTaskConfig(shapes=("C", "L"), run=RunConfig(model=model, **{**TINY_RUN, **run}), demos_per_step=6,
                           **TINY)


def _quiet(*_):
    pass


def _oracle(pred: np.ndarray, demo: np.ndarray) -> float:
    return similaritymeasures.frechet_dist(pred.astype(np.float64), demo.astype(np.float64))


def test_a_fold_scores_its_heldout_demo_of_every_shape_and_never_sees_it(tmp_path, monkeypatch):
    cfg = tiny(protocol="heldout", fold=3)
    m = train_and_evaluate(cfg, tmp_path / "a", log=_quiet)
    r = read_npz(tmp_path / "a" / "rollouts.npz")
    oracle = []
    for s in SHAPES:
        np.testing.assert_array_equal(r[f"demo_{s}"], lasa.load(s).pos[3:4].astype(np.float32))
        assert r[f"pred_{s}"].shape == (1, 1009, 2)
        oracle.append(_oracle(r[f"pred_{s}"][0], r[f"demo_{s}"][0]))
    assert m["frechet_mean"] == pytest.approx(np.mean(oracle), rel=1e-4)
    np.testing.assert_allclose(m["frechet_per_demo"], np.array(oracle)[:, None], rtol=1e-4)
    assert m["protocol"] == "heldout" and m["fold"] == 3 and m["scored_demos"] == [3]
    assert m["heldout_frechet_per_fold"] == [m["frechet_mean"]] == [m["heldout_frechet_mean"]]
    assert m["training_demos_frechet_mean"] > 0 and set(m["start_perturbation"]) == {"2.0"}
    assert np.array(m["convergence"]["final_distance_per_demo"]).shape == (2, 1)
    assert not (tmp_path / "a" / "checkpoints_heldout").exists()  # the fold is the held-out model
    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["fold"] == 3

    # Demo 3 of every shape replaced by garbage after its start point: the same training (scores on
    # the training demos) and the same drawing from demo 3's start, bit for bit.
    tamper_demo(monkeypatch, 3)
    m2 = train_and_evaluate(cfg, tmp_path / "b", log=_quiet)
    assert m2["training_demos_frechet_mean"] == m["training_demos_frechet_mean"]
    r2 = read_npz(tmp_path / "b" / "rollouts.npz")
    for s in SHAPES:
        np.testing.assert_array_equal(r2[f"pred_{s}"], r[f"pred_{s}"])
    assert m2["frechet_mean"] != m["frechet_mean"]  # scored against the garbage: the check can fail


def test_the_esl_warm_start_is_scored_beside_the_final_model(tmp_path):
    cfg = tiny("esl", readout=ReadoutConfig(kind="linear+mlp", warm_start=True, ridge=1e-3),
               optimiser=dataclasses.replace(TINY_RUN["optimiser"], steps=0), protocol="heldout", fold=5)
    m = train_and_evaluate(cfg, tmp_path, log=_quiet)
    # 0 BPTT steps: the final model is the warm start, scored by another code path
    assert m["warm_start_heldout_frechet"] == pytest.approx(m["frechet_mean"], rel=1e-6)
    assert m["warm_start_frechet"] == pytest.approx(m["training_demos_frechet_mean"], rel=1e-6)
    assert m["warm_start_heldout_frechet"] != m["warm_start_frechet"]


@pytest.fixture(scope="module")
def every_fold(tmp_path_factory):
    cfg, wd = tiny(protocol="heldout"), tmp_path_factory.mktemp("every_fold")
    return cfg, wd, train_and_evaluate(cfg, wd, log=_quiet)


def test_every_fold_is_the_mean_of_its_folds(every_fold):
    _, wd, m = every_fold
    per_fold = [json.loads((wd / "folds" / str(k) / "metrics.json").read_text()) for k in range(7)]
    assert [p["fold"] for p in per_fold] == list(range(7)) and m["fold"] is None
    assert m["heldout_frechet_per_fold"] == [p["frechet_mean"] for p in per_fold]
    assert m["frechet_mean"] == pytest.approx(np.mean(m["heldout_frechet_per_fold"]), rel=1e-12)
    assert m["heldout_frechet_mean"] == m["frechet_mean"]
    for s in SHAPES:
        assert m["per_shape"][s] == pytest.approx(np.mean([p["per_shape"][s] for p in per_fold]), rel=1e-12)
    assert m["start_perturbation"]["2.0"] == pytest.approx(np.mean([p["start_perturbation"]["2.0"] for p in per_fold]))
    assert m["convergence"]["final_distance_mean"] == pytest.approx(
        np.mean([p["convergence"]["final_distance_mean"] for p in per_fold]))
    on_train = [p["training_demos_frechet_mean"] for p in per_fold]
    assert m["training_demos_frechet_mean"] == pytest.approx(np.mean(on_train))
    r = read_npz(wd / "rollouts.npz")
    oracle = np.array([[_oracle(r[f"pred_{s}"][k], r[f"demo_{s}"][k]) for k in range(7)] for s in SHAPES])
    np.testing.assert_allclose(m["frechet_per_demo"], oracle, rtol=1e-4)  # column k: fold k's demo k
    for s in SHAPES:
        # demo k scored by fold k, in order
        np.testing.assert_array_equal(r[f"demo_{s}"], lasa.load(s).pos.astype(np.float32))


@pytest.mark.slow
def test_every_fold_resumes_fold_by_fold(every_fold, tmp_path):
    cfg, wd, m = every_fold
    shutil.copytree(wd, tmp_path / "again")
    logs = []
    again = train_and_evaluate(cfg, tmp_path / "again", log=logs.append)  # every fold resumes at its end
    assert logs.count("resumed from step 2") == 7
    assert again["heldout_frechet_per_fold"] == pytest.approx(m["heldout_frechet_per_fold"], rel=1e-6)


def _line(x0: float, n: int) -> np.ndarray:
    return np.stack([np.linspace(x0, 0.0, n), np.zeros(n)], -1).astype(np.float32)  # ends at the origin


def test_convergence_on_shape_demo_batches_known_in_closed_form():
    demos = np.stack([np.stack([_line(10.0, 50), _line(6.0, 50)]), np.stack([_line(3.0, 50), _line(20.0, 50)])])
    c = mte.convergence(glide([0.0, 0.0], 0.5), None, demos, tol=1.0)  # demos (2 shapes, 2 demos, 50, 2)
    # each drawing glides at 0.5 per point to the origin: first within 1 of it at x = 0.5, 0.5 more to go
    assert c["final_distance_mean"] == pytest.approx(0.0, abs=1e-6)
    assert np.array(c["final_distance_per_demo"]).shape == (2, 2)
    assert c["path_after_reaching_mean"] == pytest.approx(0.5, abs=1e-5) and c["reached_fraction"] == 1.0
    short = mte.convergence(glide([3.0, 0.0], 0.5), None, demos, tol=1.0)
    assert short["final_distance_mean"] == pytest.approx(3.0, abs=1e-5) and short["reached_fraction"] == 0.0
    # the same statistics as the single-task probe on the same demos, one shape at a time
    for goal in ([0.0, 0.0], [0.6, 0.3]):
        multi = mte.convergence(glide(goal, 0.5), None, demos, tol=1.0)
        per = [single.convergence(glide(goal, 0.5), None, demos[i], tol=1.0) for i in range(2)]
        np.testing.assert_allclose(multi["final_distance_per_demo"], [p["final_distance_per_demo"] for p in per],
                                   atol=1e-6)
        assert multi["points"] == per[0]["points"]


def test_start_perturbation_on_shape_demo_batches():
    # a glide to the demo's end from a start displaced by r: Fréchet = r (the start's distance)
    demos = np.stack([_line(10.0, 41)[None], _line(8.0, 41)[None]])  # (2, 1, 41, 2)
    sp = mte.start_perturbation(glide([0.0, 0.0], 0.25), None, demos, radii=(2.0, 3.0), n_angles=4)
    assert sp == pytest.approx({"2.0": 2.0, "3.0": 3.0}, abs=1e-4)


def test_default_config_carries_the_protocol_and_refuses_bad_input():
    c = default_config("ff", "C,L", 0, 5, protocol="heldout", fold=2)
    assert (c.run.protocol, c.run.fold, c.heldout) == ("heldout", 2, False)  # a fold is itself held out
    train = default_config("ff", "C,L", 0, 5)
    assert (train.run.protocol, train.heldout) == ("train", False)  # the legacy demo-6 model only when asked
    assert default_config("ff", "C,L", 0, 5, heldout=True).heldout
    assert not default_config("ff", "C,L", 0, 5, heldout=True, protocol="heldout", fold=1).heldout
    for kw, match in ((dict(protocol="loo"), "protocol='loo'"), (dict(protocol="heldout", fold=7), "fold=7"),
                      (dict(fold=2), "fold=2: a fold needs protocol 'heldout'")):
        with pytest.raises(InvalidConfigError, match=match):
            default_config("ff", "C,L", 0, 5, **kw)
