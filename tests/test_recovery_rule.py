"""The rule J of the ridge selection (esl_mjx.learn.ridge_selection, ``ridge_rule="recovery"``): the pushed
drawings' ρ_tail against closed forms, and the (σ, λ) selection against a loop that fits every candidate
and inner fold from scratch and applies J by hand."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser, normalise
from esl_mjx.learn import ridge_selection
from esl_mjx.learn.config import DataConfig, EvaluationConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.pipeline import fit_esn_readout, fit_esn_readouts
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.push import template_policy
from esl_mjx.models.policy import Policy


def contracting(a=0.99, goal=(1.0, -2.0), stride=4):
    """chunk(i) = goal + (p − goal) a^i: a push δ fed at point n₀ leaves δ a^(j − n₀) at point j > n₀."""
    goal = jnp.asarray(goal, jnp.float32)

    def step(params, carry, p):
        powers = a ** jnp.arange(1, stride + 1, dtype=p.dtype)
        return carry, goal + (p - goal)[..., None, :] * powers[:, None]

    return Policy("contract", lambda params, batch: jnp.zeros(batch), step, stride)


def test_push_tails_are_the_closed_forms():
    demos = np.cumsum(np.ones((2, 41, 2), np.float32), axis=1)  # 41 points: 10 queries of 4
    tails = ridge_selection.push_tails(contracting(), {}, demos, radius=5.0, after=(2, 5), n_angles=4)
    n = 41 // 4  # the tail: the last 10 of the 41 points
    for q, got in tails.items():
        ref = np.mean(0.99 ** (np.arange(41 - n, 41) - 4 * q))
        assert len(got) == 2 * 4 and np.allclose(got, ref, atol=1e-5)
    pol, par = template_policy(demos[0], stride=4)  # open loop: every later point keeps the push
    assert np.allclose(ridge_selection.push_tails(pol, par, demos[:1], radius=5.0, after=(2, 5), n_angles=4)[5],
                       1.0, atol=1e-5)


def _tiny() -> RunConfig:
    return RunConfig(model="esl", shape="Sshape", protocol="heldout", fold=2, hidden=8,
                     reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                     data=DataConfig(input_noise=0.02, noise_from_window=1, window_stride=48, n_windows=21),
                     readout=ReadoutConfig(kind="linear+mlp", warm_start=True, warm_ridges=(1e-2, 1.0),
                                           ridge_selection="inner_folds", warm_noises=(0.0, 0.2),
                                           ridge_rule="recovery"),
                     evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1,
                                                 start_radii=()))


def test_noise_and_ridge_chosen_by_j_as_a_loop_of_fresh_fits_chooses_them():
    cfg = _tiny()
    data = lasa.load(cfg.shape)
    train_pos = data.pos[[k for k in range(7) if k != cfg.fold]]
    norm = fit_normaliser(train_pos)
    policy, params, graphdef = init_policy(cfg, norm)
    windows = lambda pos: cfg.windows(normalise(jnp.asarray(pos, jnp.float32), norm))
    lam, tr, rec = ridge_selection.select_ridge(
        cfg, lambda c, w, lams: fit_esn_readouts(c, graphdef, params, w.inputs, w.targets, lams),
        windows, policy, params, train_pos, data.dt, "inner_folds")

    best, scores = None, {}
    for sigma in (0.0, 0.2):
        for lam_ in (1e-2, 1.0):
            c = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, input_noise=sigma),
                                    readout=dataclasses.replace(cfg.readout, ridge=lam_))
            fr, tails = [], {5: [], 10: []}
            for j in range(6):
                w = windows(np.delete(train_pos, j, axis=0))
                t = fit_esn_readout(c, graphdef, params, w.inputs, w.targets)
                fr.append(ridge_selection._score(policy, params, t, train_pos[j:j + 1], data.dt, c)[0])
                for q, v in ridge_selection.push_tails(policy, {**params, "trainable": t}, train_pos[j:j + 1]).items():
                    tails[q] += v
            rho = {q: float(np.median(v)) for q, v in tails.items()}
            j_score = float(np.mean(fr)) + 10.0 * max(0.0, max(rho.values()) - 0.2)
            scores[(sigma, lam_)] = j_score
            got = rec["by_noise"][str(sigma)][str(lam_)]
            assert got["score"] == pytest.approx(j_score, rel=1e-5)
            assert got["rho_tail_q5"] == pytest.approx(rho[5], rel=1e-5, abs=1e-6)
            if best is None or j_score < best[0]:
                best = (j_score, sigma, lam_)
    assert len({round(v, 6) for v in scores.values()}) == 4  # σ and λ both matter here, so the check can fail
    assert (rec["input_noise"], rec["ridge"]) == best[1:] and lam == best[2]
    c = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, input_noise=best[1]),
                            readout=dataclasses.replace(cfg.readout, ridge=best[2]))
    w = windows(train_pos)
    ref = fit_esn_readout(c, graphdef, params, w.inputs, w.targets)  # the pick refitted on every training demo
    np.testing.assert_allclose(np.asarray(tr["readout"]["linear"]["kernel"][...]),
                               np.asarray(ref["readout"]["linear"]["kernel"][...]), rtol=1e-4, atol=1e-6)


def test_extra_noise_copies_sit_beside_the_input_noise_ones():
    from esl_mjx.data.windows import noisy_copies
    from esl_mjx.learn.pipeline import ridge_rows

    rng = np.random.default_rng(0)
    x, y = jnp.asarray(rng.normal(size=(3, 21, 2)), jnp.float32), jnp.asarray(rng.normal(size=(3, 21, 48, 2)), jnp.float32)
    cfg = dataclasses.replace(_tiny(), data=DataConfig(input_noise=0.02, noise_from_window=1, extra_noise=0.2))
    xs, ys = ridge_rows(cfg, x, y)
    x0, _ = noisy_copies(x, y, 0.02, 1, 8, cfg.seed)
    assert xs.shape == (3 * 17, 21, 2) and ys.shape == (3 * 17, 21, 48, 2)
    np.testing.assert_array_equal(xs[:27], x0)  # the input_noise copies are the ones without extra_noise
    extra = np.asarray(xs[27:] - jnp.concatenate([x] * 8))
    assert np.all(extra[:, 0] == 0) and 0.18 < extra[:, 1:].std() < 0.22  # from window 1, std 0.2, clean targets
    np.testing.assert_array_equal(ys, jnp.concatenate([y] * 17))
    plain, _ = ridge_rows(dataclasses.replace(cfg, data=DataConfig(input_noise=0.02, noise_from_window=1)), x, y)
    np.testing.assert_array_equal(plain, x0)
    picked = ridge_selection._at_noise(dataclasses.replace(cfg, readout=dataclasses.replace(
        cfg.readout, warm_noise_field="extra_noise")), 0.1)
    assert (picked.data.input_noise, picked.data.extra_noise) == (0.02, 0.1)
