"""The recovery study's two shortcuts against the library: the inner folds' ridge fits (primal Gram
blocks, dual submatrices) against esn.ridge on the rows themselves, and the one-compile Scorer against
push_metrics and convergence."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.learn.evaluation import convergence
from esl_mjx.learn.push import push_metrics
from esl_mjx.models.esn import ridge
from esl_mjx.models.policy import Policy
from studies.recovery.fit import ridge_fits
from studies.recovery.recipes import choose, rule_j
from studies.recovery.score import Scorer


@pytest.mark.parametrize("n", [7, 40])  # fewer unknowns than rows (primal blocks) / more (the dual's submatrices)
def test_inner_folds_are_the_ridge_of_the_other_demos(n):
    rng = np.random.default_rng(0)
    xs = [rng.normal(size=(int(rng.integers(4, 9)), n)).astype(np.float32) for _ in range(3)]  # 3 demos' rows
    ys = [rng.normal(size=(len(x), 4)).astype(np.float32) for x in xs]
    fits = ridge_fits(xs, ys, lams=(0.5, 3.0))
    for lam in (0.5, 3.0):
        w, b = fits["inner"][lam][1]
        w_ref, b_ref = ridge(np.concatenate([xs[0], xs[2]]), np.concatenate([ys[0], ys[2]]), lam)
        np.testing.assert_allclose(w, w_ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(b, b_ref, rtol=1e-5, atol=1e-6)
        w, b = fits["outer"][lam]
        w_ref, b_ref = ridge(np.concatenate(xs), np.concatenate(ys), lam)
        np.testing.assert_allclose(w, w_ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(b, b_ref, rtol=1e-5, atol=1e-6)


def contracting(a=0.999, goal=(1.0, -2.0), stride=48):
    goal = jnp.asarray(goal, jnp.float32)

    def step(params, carry, p):
        powers = (a * params["s"]) ** jnp.arange(1, stride + 1, dtype=p.dtype)
        return carry, goal + (p - goal)[..., None, :] * powers[:, None]

    return Policy("contract", lambda params, batch: jnp.zeros(batch), step, stride)


def test_scorer_numbers_are_push_metrics_and_convergence():
    pol, params = contracting(), {"s": jnp.float32(1.0)}
    t = np.linspace(0, 1, 1000)[:, None]
    demo = np.hstack([30 * (1 - t), 10 * np.sin(3 * t)]).astype(np.float32)
    got = Scorer(pol).heldout(params, demo)
    ref = push_metrics(pol, params, demo[None], radii=(5.0,), after=(5, 10))["by"]
    for q in (5, 10):
        r = ref[f"r5_q{q}"]
        np.testing.assert_allclose(np.median(got[f"q{q}"]["rho_tail"]), r["rho_tail_median"], rtol=1e-6)
        np.testing.assert_allclose(np.median(got[f"q{q}"]["rho_end"]), r["rho_end_median"], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(np.median(got[f"q{q}"]["pushed_frechet"]), r["pushed_frechet_median"], rtol=1e-6)
    conv = convergence(pol, params, demo[None])
    assert got["convergence"]["final_distance_mean"] == conv["final_distance_mean"]
    # the contraction's push ratio in closed form: a push after query q shrinks by a^(n − 48 q) at point n
    n = np.arange(1009 - 1009 // 4, 1009)
    np.testing.assert_allclose(got["q5"]["rho_tail"], np.mean(0.999 ** (n - 240)), rtol=1e-4)


def test_rule_j_prefers_recovery_only_past_the_bar():
    assert rule_j(3.0, 0.2, 0.19) == 3.0 and abs(rule_j(3.0, 0.3, 0.1) - 4.0) < 1e-12
    row = lambda f, r: {str(lam): {"frechet_mean": f + lam * 1e-4, "rho_tail_q5": r, "rho_tail_q10": r}
                        for lam in (0.1, 1.0, 10.0, 100.0, 1000.0)}
    inner = {"fits": row(2.0, 0.5), "returns": row(3.5, 0.15), "both": row(2.9, 0.2)}
    assert choose(inner, ("fits", "returns", "both"), "J")[:2] == ("both", 0.1)
    assert choose(inner, ("fits", "returns", "both"), "frechet")[:2] == ("fits", 0.1)


def test_report_pools_folds_and_directions():
    from studies.recovery.report import gather, rows_of

    def scores(f, rho5, rho10, final):
        push = lambda rho: {"rho_tail": rho, "rho_end": [0.0] * len(rho), "pushed_frechet": [f] * len(rho),
                            "first_step": [0.1] * len(rho)}
        return {"frechet": f, "q5": push(rho5), "q10": push(rho10), "convergence": {"final_distance_mean": final}}

    fold = lambda f, rho5, rho10, final: {"recipes": {"recover": {"setting": "dart_s0.2", "ridge": 10.0,
                                                                  "heldout": scores(f, rho5, rho10, final)}},
                                          "templates": {}}
    rec = {"shape": "Sshape", "folds": {"0": fold(2.0, [0.1, 0.5], [0.2, 0.2], 0.5), "1": fold(4.0, [0.3, 0.9], [0.4, 0.6], 1.5)}}
    (row,) = rows_of(gather([rec]))
    # Fréchet mean 3.0, worst fold 1; ρ_tail q5 median of the pooled 0.1, 0.5, 0.3, 0.9 = 0.4; q10 of 0.2, 0.2, 0.4, 0.6 = 0.3
    assert row[:7] == ["Sshape", "recover", "2", "3.00", "4.00 (fold 1)", "0.40", "0.30"]
    assert row[-2:] == ["1.00", "dart_s0.2 λ 10 ×2"]


def test_report_takes_ff_recorded_where_no_scored_run_is():
    from studies.recovery.report import gather, report

    push = {"rho_tail": [0.1], "rho_end": [0.0], "pushed_frechet": [2.0], "first_step": [0.1]}
    scores = lambda f: {"frechet": f, "q5": push, "q10": push, "convergence": {"final_distance_mean": 0.5}}
    rec = {"shape": "GShape", "folds": {str(k): {"recipes": {"dart": {"setting": "dart_s0.1", "ridge": 1.0,
                                                                        "heldout": scores(2.0 + k)}},
                                                "templates": {}} for k in (0, 1)}}
    run = lambda k, f, shape="GShape": {"model": "ff", "shape": shape, "seed": 0, "protocol": "heldout", "fold": k,
                                        "frechet_mean": f}
    protocol = {"ff/GShape/fold0_seed0": run(0, 4.0), "ff/GShape/fold1_seed0": run(1, 1.0),
                "ff/Sshape/fold0_seed0": run(0, 9.0, "Sshape"), "esl/GShape/fold0_seed0": {**run(0, 7.0), "model": "esl"}}
    table = gather([rec, protocol])
    assert set(table) == {"GShape"} and set(table["GShape"]) == {"dart", "ff"}  # no shape or variant the study lacks
    assert table["GShape"]["ff"] == {0: {"frechet": 4.0, "recorded": True}, 1: {"frechet": 1.0, "recorded": True}}
    text = report([rec, protocol])
    assert "| GShape | ff | 2 | 2.50 | 4.00 (fold 0) | – |" in text
    # dart 2.5 on folds 0, 1 against FF's recorded 2.5: met (≤)
    assert "Fréchet 2.50 vs 1 × ff (recorded) 2.50 on 2 folds (yes)" in text
    with pytest.raises(Exception, match="ff/GShape/fold1_seed0"):
        gather([rec, protocol, {"ff/GShape/fold1_seed0": run(1, 1.5)}])


def test_paired_lines_pair_each_fold_with_the_template():
    from studies.recovery.report import gather, paired_lines

    def scores(f, pushed):
        push = {"rho_tail": [0.1], "rho_end": [0.0], "pushed_frechet": [pushed], "first_step": [0.1]}
        return {"frechet": f, "q5": push, "q10": push, "convergence": {"final_distance_mean": 0.5}}

    fold = lambda f, p, t: {"recipes": {"dart_mix": {"setting": "dart_mix_s0.1", "ridge": 1.0, "heldout": scores(f, p)}},
                            "templates": {"inner_prior": scores(t, 2 * t)}}
    rec = {"shape": "GShape", "folds": {"0": fold(2.0, 2.0, 3.0), "1": fold(4.0, 3.0, 3.0)}}
    (line,) = paired_lines(gather([rec]))
    # held out: differences -1, +1 (mean 0, CI from the two); pushed: 2 - 6 and 3 - 6
    assert line.startswith("dart_mix − inner_prior, 2 folds of GShape: held-out Fréchet 3.00 vs 3.00: +0.00 [-1.00, +1.00], "
                           "below on 1 of 2; pushed Fréchet 2.50 vs 6.00: -3.50 [-4.00, -3.00], below on 2 of 2")
