"""The nested grid search (esl_mjx.learn.nested_grid) against the pipeline: on a one-reservoir grid its
inner scores are ridge_selection's leave-one-out scores, its λ the pipeline's choice and its held-out
score the pipeline's held-out Fréchet of that fold (two independent code paths: vmapped λ path and
eigendecomposition vs one Cholesky fit and one evaluate per λ); with input noise, each inner fold's
readout from the Gram matrix's sub-block against a float64 Cholesky fit of its rows."""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.learn.config import DataConfig, EvaluationConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.nested_grid import nested_choice, nested_fold

BASE = RunConfig(model="esn", shape="Sshape",
                 reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1, spectral_radius=0.8, leak=0.75,
                                           input_scale=1.0),
                 data=DataConfig(window_stride=48, n_windows=21, input_noise=0.0, noise_from_window=1))


def test_one_point_grid_is_the_pipelines_inner_fold_ridge_selection(tmp_path):
    from esl_mjx.learn.pipeline import train_and_evaluate

    lams = (0.1, 100.0)
    grid = dict(spectral_radius=(0.8,), leak=(0.75,), input_scale=(1.0,), ridge=lams)
    out = nested_fold(BASE, 2, grid, log=lambda s: None)
    cfg = dataclasses.replace(BASE, protocol="heldout", fold=2,
                              readout=ReadoutConfig(warm_ridges=lams, ridge_selection="inner_folds"),
                              evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1,
                                                          start_radii=()))
    m = train_and_evaluate(cfg, tmp_path / "run", progress=False)
    by_ridge = json.loads((tmp_path / "run" / "ridge.json").read_text())["by_ridge"]
    for lam in lams:
        assert out["inner"][f"0.8,0.75,1,{lam:g}"] == pytest.approx(by_ridge[str(lam)]["score"], rel=1e-3)
    assert out["chosen"]["ridge"] == m["ridge"]
    assert out["chosen_heldout"] == pytest.approx(m["frechet_mean"], rel=1e-3)
    assert len(set(out["inner"].values())) == 2  # λ matters here, so the comparison can fail


def test_two_reservoirs_choose_by_inner_score_only():
    grid = dict(spectral_radius=(0.2, 0.8), leak=(0.75,), input_scale=(1.0,), ridge=(1.0,))
    out = nested_fold(BASE, 0, grid, log=lambda s: None)
    best = min(out["inner"], key=out["inner"].get)
    assert nested_choice(out["inner"]) == tuple(float(v) for v in best.split(","))
    assert out["chosen_heldout"] == out["heldout"][best] and out["chosen_inner"] == out["inner"][best]
    assert out["inner"]["0.2,0.75,1,1"] != out["inner"]["0.8,0.75,1,1"]


def test_inner_fold_readouts_from_the_gram_blocks_match_a_fit_of_their_rows():
    from esl_mjx.data import lasa
    from esl_mjx.data.windows import fit_normaliser, noisy_copies, normalise
    from esl_mjx.learn.nested_grid import _fold_fits
    from esl_mjx.learn.policies import build_model
    from esl_mjx.models.esn import harvest_states, ridge

    cfg = dataclasses.replace(BASE, data=dataclasses.replace(BASE.data, input_noise=0.02))
    pos = lasa.load("Sshape").pos[:4]
    norm = fit_normaliser(pos)
    model = build_model(cfg)
    kern, bias = _fold_fits(model, cfg, pos, norm, (0.5, 50.0))
    assert kern.shape == (5, 2, 64, 96) and bias.shape == (5, 2, 96)
    win = cfg.windows(normalise(jnp.asarray(pos, jnp.float32), norm))
    x, y = noisy_copies(win.inputs, win.targets, 0.02, 1, 8, cfg.seed)
    xs, ys = np.asarray(harvest_states(model, x)), np.asarray(y).reshape(*x.shape[:2], -1)
    for j in (1, None):
        keep = np.tile(np.arange(4), 9) != j
        for i, lam in enumerate((0.5, 50.0)):
            w, b = ridge(xs[keep].reshape(-1, 64), ys[keep].reshape(-1, 96), lam)
            f = 4 if j is None else j
            np.testing.assert_allclose(kern[f, i], w, rtol=1e-3, atol=1e-5)
            np.testing.assert_allclose(bias[f, i], b, rtol=1e-3, atol=1e-5)
    assert not np.allclose(kern[0, 0], kern[4, 0], atol=1e-3)  # leaving a demo out changes the fit


def test_report_compares_the_nested_choice_with_the_fixed_point_on_the_same_fits(tmp_path, capsys):
    from eval.nested_grid import main
    from esl_mjx.report.nested_grid import summary_rows

    def fold(k, nested, fixed):  # the nested choice at S 0.5; the fixed point's best λ is 10 by inner score
        inner = {"0.5,0.75,2,1": 1.0, "0.95,0.75,2,1": 3.0, "0.95,0.75,2,10": 2.0}
        held = {"0.5,0.75,2,1": nested, "0.95,0.75,2,1": 99.0, "0.95,0.75,2,10": fixed}
        return {"fold": k, "inner": inner, "heldout": held, "chosen_inner": 1.0, "chosen_heldout": nested,
                "chosen": {"spectral_radius": 0.5, "leak": 0.75, "input_scale": 2.0, "ridge": 1.0}}
    data = {"shape": "Sshape", "folds": [fold(0, 2.0, 4.0), fold(1, 5.0, 4.0)]}
    assert summary_rows([data]) == [["Sshape", "0", "2", "3.50", "4.00", "0.88", "1 of 2"]]
    path = tmp_path / "nested_S.json"
    path.write_text(json.dumps(data))
    assert main([str(path)]) == 0
    assert "| Sshape | 0 | 1 | 0.5 / 0.75 / 2 / 1 | 1.00 | 5.00 | 10 | 2.00 | 4.00 |" in capsys.readouterr().out
    assert main([str(tmp_path / "missing.json")]) == 2


def test_nested_cli_refuses_bad_folds_and_another_searchs_file_before_compute(tmp_path, capsys):
    from train.grid import main

    assert main(["--nested", "--shape", "S", "--folds", "7", "--out", str(tmp_path / "a.json")]) == 2
    assert "--folds '7'" in capsys.readouterr().err and not (tmp_path / "a.json").exists()
    other = tmp_path / "b.json"
    other.write_text(json.dumps({"shape": "Sshape", "seed": 1, "folds": []}))
    assert main(["--nested", "--shape", "S", "--folds", "0", "--out", str(other)]) == 2
    assert "another search" in capsys.readouterr().err
    assert main(["--nested", "--shape", "S"]) == 2
