"""Every λ of a ridge grid from one factorisation, against one fit per λ.

References: :func:`~esl_mjx.models.esn.spectral_ridge` (one eigendecomposition) against the direct
solve ``np.linalg.solve(G + λ I, R)``, a badly conditioned Gram matrix included; the single-task λ
selection (one harvest and one Gram matrix per fold, :func:`esl_mjx.learn.pipeline.fit_esn_readouts`)
against the loop it replaced (one :func:`~esl_mjx.learn.pipeline.fit_esn_readout` per λ and fold),
bit for bit: the same λ, scores and readout weights.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser, normalise
from esl_mjx.learn import ridge_selection
from esl_mjx.learn.config import DataConfig, EvaluationConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.pipeline import fit_esn_readout, fit_esn_readouts
from esl_mjx.learn.policies import init_policy
from esl_mjx.models.esn import spectral_ridge

LAMS = (1e-8, 1e-4, 1e-2, 1.0, 100.0)


def _rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.mark.parametrize("rows,cols", [(40, 12), (12, 40)])  # primal XᵀX and dual XXᵀ shapes of a Gram matrix
def test_spectral_ridge_is_the_direct_solve_at_every_lambda(rows, cols):
    rng = np.random.default_rng(0)
    x, r = rng.normal(size=(rows, cols)), rng.normal(size=(min(rows, cols), 3))
    g = x.T @ x if rows > cols else x @ x.T
    w = spectral_ridge(g, r, LAMS)
    assert w.shape == (len(LAMS), *r.shape) and w.dtype == np.float64
    for lam, wl in zip(LAMS, w):
        assert _rel(wl, np.linalg.solve(g + lam * np.eye(len(g)), r)) < 1e-9, lam


def test_spectral_ridge_on_a_badly_conditioned_gram_matrix():
    # singular values 1 .. 1e-7 (the Gram's eigenvalues 1 .. 1e-14) and a rank-deficient direction:
    # cond(G + λ I) is ~1/λ, up to 1e8 at λ = 1e-8, where both solves lose ~8 digits
    rng = np.random.default_rng(1)
    u, _ = np.linalg.qr(rng.normal(size=(60, 30)))
    v, _ = np.linalg.qr(rng.normal(size=(30, 30)))
    s = np.concatenate([np.logspace(0, -7, 29), [0.0]])
    x = (u * s) @ v.T
    g, r = x.T @ x, x.T @ rng.normal(size=(60, 4))
    assert np.linalg.cond(g) > 1e14
    for lam, wl in zip(LAMS, spectral_ridge(g, r, LAMS)):
        assert _rel(wl, np.linalg.solve(g + lam * np.eye(30), r)) < 1e-5, lam


def test_spectral_ridge_of_float32_inputs_is_the_float64_solve():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(50, 20)).astype(np.float32)
    g, r = x.T @ x, rng.normal(size=(20, 2)).astype(np.float32)
    g64, r64 = g.astype(np.float64), r.astype(np.float64)
    for lam, wl in zip(LAMS[1:], spectral_ridge(g, r, LAMS[1:])):
        assert wl.dtype == np.float64
        assert _rel(wl, np.linalg.solve(g64 + lam * np.eye(20), r64)) < 1e-10
        direct32 = np.linalg.solve(g + np.float32(lam) * np.eye(20, dtype=np.float32), r)  # float32 LAPACK
        assert _rel(wl.astype(np.float32), direct32) < 1e-5


# --- the single-task λ selection: one harvest and one Gram matrix per fold, the numbers of one fit per λ ---

def _tiny(model: str, selection: str) -> RunConfig:
    readout = dict(kind="linear+mlp", warm_start=True) if model == "esl" else {}
    return RunConfig(model=model, shape="Sshape", protocol="heldout", fold=2, hidden=8,
                     reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                     data=DataConfig(input_noise=0.02, noise_from_window=1, window_stride=48, n_windows=21),
                     readout=ReadoutConfig(warm_ridges=(1e-6, 1e-2, 1.0), ridge_selection=selection, **readout),
                     evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1,
                                                 start_radii=()))


def _select_one_fit_per_lambda(cfg, fit, windows, policy, params, train_pos, dt, selection):
    """The selection as it was: every λ and every fold fitted from scratch (harvest, Gram, solve)."""
    by_ridge, best, all_windows = {}, None, windows(train_pos)
    for lam in cfg.readout.warm_ridges:
        c = ridge_selection._at_ridge(cfg, lam)
        if selection == "inner_folds":
            folds = [ridge_selection._score(policy, params, fit(c, windows(np.delete(train_pos, j, axis=0))),
                                            train_pos[j:j + 1], dt, c)[0] for j in range(train_pos.shape[0])]
            score, rec, trainable = float(np.mean(folds)), {"inner_fold_frechet": folds}, None
        else:
            trainable = fit(c, all_windows)
            score, rec = ridge_selection._score(policy, params, trainable, train_pos, dt, c)
        by_ridge[str(lam)] = {"score": score, **rec}
        if best is None or score < best[0]:
            best = (score, lam, trainable)
    score, lam, trainable = best
    trainable = trainable if trainable is not None else fit(ridge_selection._at_ridge(cfg, lam), all_windows)
    return lam, trainable, {"ridge": lam, "score": score, "selection": selection, "by_ridge": by_ridge}


def _kernel(graphdef, trainable, fixed) -> np.ndarray:
    lin = nnx.merge(graphdef, trainable, fixed).readout.linear
    return np.concatenate([np.asarray(lin.kernel[...]), np.asarray(lin.bias[...])[None]])


@pytest.mark.parametrize("model,selection", [("esn", "inner_folds"), ("esl", "inner_folds"),
                                             ("esn", "training_demos")])
def test_selection_from_one_gram_per_fold_is_the_one_fit_per_lambda_selection(model, selection, monkeypatch):
    # The scorer is a stand-in (a closed-loop drawing per call would make this a minute's test): a fixed
    # function of the readout it is given and of the demos it scores, logging both. Equal logs mean the
    # same readout scored on the same demos for every (λ, fold); the drawing is deterministic, so the
    # real scores are equal too (tests/test_protocol.py and tests/test_nested_grid.py run it end to end).
    cfg = _tiny(model, selection)
    data = lasa.load(cfg.shape)
    train_pos = data.pos[[k for k in range(7) if k != cfg.fold]]
    norm = fit_normaliser(train_pos)
    policy, params, graphdef = init_policy(cfg, norm)
    logs = []

    def score(policy, params_, trainable, demos, dt, c):
        k = _kernel(graphdef, trainable, params["fixed"])
        logs[-1].append((c.readout.ridge, k, np.asarray(demos)))
        return float(np.abs(k).mean() * (1.0 + np.abs(np.asarray(demos)).mean())), {}
    monkeypatch.setattr(ridge_selection, "_score", score)

    def windows(pos):
        return cfg.windows(normalise(jnp.asarray(pos, jnp.float32), norm))
    args = (windows, policy, params, train_pos, data.dt, selection)
    logs.append([])
    lam, tr, rec = ridge_selection.select_ridge(
        cfg, lambda c, w, lams: fit_esn_readouts(c, graphdef, params, w.inputs, w.targets, lams), *args)
    logs.append([])
    lam0, tr0, rec0 = _select_one_fit_per_lambda(
        cfg, lambda c, w: fit_esn_readout(c, graphdef, params, w.inputs, w.targets), *args)
    assert lam == lam0 and rec == rec0  # every score, bit for bit
    assert len({r["score"] for r in rec["by_ridge"].values()}) == 3  # λ matters here, so the check can fail
    np.testing.assert_array_equal(_kernel(graphdef, tr, params["fixed"]), _kernel(graphdef, tr0, params["fixed"]))
    new, old = (sorted(log, key=lambda e: (e[0], e[2].tobytes())) for log in logs)  # fold-major vs λ-major
    assert len(new) == len(old) == 3 * (6 if selection == "inner_folds" else 1)
    for (lam_n, k_n, d_n), (lam_o, k_o, d_o) in zip(new, old):
        assert lam_n == lam_o
        np.testing.assert_array_equal(d_n, d_o)
        np.testing.assert_array_equal(k_n, k_o)


def test_fit_esn_readouts_is_fit_esn_readout_at_every_lambda_and_each_state_its_own():
    cfg = _tiny("esl", "inner_folds")
    pos = lasa.load(cfg.shape).pos
    norm = fit_normaliser(pos)
    _, params, graphdef = init_policy(cfg, norm)
    win = cfg.windows(normalise(jnp.asarray(pos, jnp.float32), norm))
    before = [np.array(a) for a in jax.tree.leaves(params["trainable"])]
    lams = cfg.readout.warm_ridges
    path = [_kernel(graphdef, t, params["fixed"]) for t in fit_esn_readouts(cfg, graphdef, params, win.inputs,
                                                                            win.targets, lams)]
    for lam, k in zip(lams, path):
        one = fit_esn_readout(dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, ridge=lam)), graphdef,
                              params, win.inputs, win.targets)
        np.testing.assert_array_equal(k, _kernel(graphdef, one, params["fixed"]))
    assert np.abs(path[0] - path[-1]).max() > 1e-3  # different λ, different readouts: none rewrote another
    for a, b in zip(before, jax.tree.leaves(params["trainable"])):
        np.testing.assert_array_equal(a, np.asarray(b))
