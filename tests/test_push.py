"""Push recovery (esl_mjx.learn.push) against closed forms: a contracting policy whose pushed
drawing is known exactly, and the open-loop template whose ρ is 1 by construction."""

import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn import push
from esl_mjx.learn.rollout import rollout
from esl_mjx.models.policy import Policy

A, S, GOAL = 0.9, 4, np.array([1.0, -2.0], np.float32)


def contracting_policy(a=A, stride=S):
    """chunk_i = g + (p − g) a^i, i = 1..s: point n of a drawing from s0 is g + (s0 − g) a^n, and a
    push δ after query q adds δ a^(n − q s) to every point n > q s."""
    def step(params, carry, p):
        powers = a ** jnp.arange(1, stride + 1, dtype=p.dtype)
        return carry, GOAL + (p - GOAL)[..., None, :] * powers[:, None]

    return Policy("contract", lambda params, batch: jnp.zeros(batch), step, stride)


def test_pushed_drawing_matches_the_closed_form():
    pol, q, queries, delta = contracting_policy(), 3, 10, np.array([3.0, 4.0], np.float32)
    s0 = np.array([10.0, 5.0], np.float32)
    x = np.asarray(push.pushed_rollout(pol, {}, jnp.asarray(s0), queries, q, jnp.asarray(delta)))
    n = np.arange(1 + queries * S)[:, None]
    want = GOAL + (s0 - GOAL) * A ** n + (n > q * S) * delta * A ** np.clip(n - q * S, 0, None)
    np.testing.assert_allclose(x, want, rtol=1e-5, atol=1e-5)

    base = np.asarray(push.pushed_rollout(pol, {}, jnp.asarray(s0), queries, q, jnp.zeros(2)))
    np.testing.assert_array_equal(base, np.asarray(rollout(pol, {}, jnp.asarray(s0), queries)))  # zero push = rollout
    r = 5.0
    t = base.shape[0]
    tail = np.arange(t - t // 4, t)
    assert float(push.tail_ratio(x, base, r)) == pytest.approx(np.mean(A ** (tail - q * S)), rel=1e-5)
    assert float(push.end_ratio(x, base, r)) == pytest.approx(A ** (t - 1 - q * S), rel=1e-5)


def test_open_loop_template_has_rho_one_and_contracting_policy_its_closed_form():
    t = np.linspace(0.0, 1.0, 41)[:, None]
    demo = np.hstack([20 * t, 10 * np.sin(3 * t)]).astype(np.float32)  # 41 points: 10 queries of 4
    demos = demo[None]
    pol, par = push.template_policy(demo, stride=S)
    out = push.push_metrics(pol, par, demos, radii=(2.0, 5.0), n_angles=4)
    assert out["after"] == [2, 5] and out["queries"] == 10
    for v in out["by"].values():
        assert v["rho_tail_median"] == pytest.approx(1.0, abs=1e-5)
        assert v["rho_end_median"] == pytest.approx(1.0, abs=1e-5)
    unpushed = np.asarray(rollout(pol, par, jnp.asarray(demo[0]), 10))
    np.testing.assert_allclose(unpushed[:41], demo, atol=1e-5)  # the template replays its curve

    c = push.push_metrics(contracting_policy(), {}, demos, radii=(5.0,), after=(3,), n_angles=4)
    n = np.arange(41 - 41 // 4, 41)
    assert c["by"]["r5_q3"]["rho_tail_median"] == pytest.approx(np.mean(A ** (n - 12)), rel=1e-4)
    assert c["by"]["r5_q3"]["rho_end_median"] == pytest.approx(A ** 28, rel=1e-4)


def test_multi_task_batch_of_shapes_against_the_closed_form():
    """Demos (S, D, T, 2) with a task input per shape (S, 1, 1) that broadcasts against positions
    (S, D, 2), as a multi-task policy's: shape s contracts at rate a_s, so its ρ_tail is the closed
    form of ``contracting_policy(a_s)`` and the median over 2 shapes × 1 demo × 4 directions is the
    mean of the two."""
    rates = np.array([0.9, 0.7], np.float32)

    def step(params, carry, p):
        powers = params["task"] ** jnp.arange(1, S + 1, dtype=p.dtype)  # (S, 1, s)
        return carry, GOAL + (p - GOAL)[..., None, :] * powers[..., None]

    pol = Policy("contract_per_task", lambda params, batch: jnp.zeros(batch), step, S)
    t = np.linspace(0.0, 1.0, 41)[:, None]
    demo = np.hstack([20 * t, 10 * np.sin(3 * t)]).astype(np.float32)
    demos = np.stack([demo[None], demo[None] + 3.0])  # (2, 1, 41, 2)
    out = push.push_metrics(pol, {"task": jnp.asarray(rates)[:, None, None]}, demos, radii=(5.0,), after=(3,),
                            n_angles=4)
    n = np.arange(41 - 41 // 4, 41)
    tails = [np.mean(a ** (n - 12.0)) for a in rates]
    assert out["by"]["r5_q3"]["rho_tail_median"] == pytest.approx(np.mean(tails), rel=1e-4)
    assert out["by"]["r5_q3"]["rho_end_median"] == pytest.approx(np.mean(rates.astype(np.float64) ** 28), rel=1e-3)


@pytest.mark.parametrize("radii, after, match", [((-1.0,), (3,), "radius -1.0"), ((0.0,), (3,), "radius 0.0"),
                                                 ((2.0,), (10,), "after query 10"), ((2.0,), (0,), "after query 0")])
def test_bad_push_is_refused_naming_the_value(radii, after, match):
    with pytest.raises(InvalidConfigError, match=match):
        push.check_push(radii, after, queries=10)
