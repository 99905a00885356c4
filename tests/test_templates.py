"""The no-model templates as policies (esl_mjx.learn.templates) against the NumPy start predictors:
the JAX curve of every predictor, the closed-loop drawing, ρ = 1 out of the push evaluation."""

import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.transplant import move_start
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn import templates
from esl_mjx.learn.push import push_metrics
from esl_mjx.learn.rollout import rollout
from esl_mjx.learn.start_predictors import START_PREDICTORS, choose_start_predictor, start_predictions

POS = lasa.load("S").pos  # (7, 1000, 2)


@pytest.mark.parametrize("name", START_PREDICTORS)
def test_jax_curve_equals_the_numpy_predictor_for_every_start(name):
    rest = np.float32(POS[1:])
    starts = np.float32(np.stack([POS[0, 0], POS[0, 0] + [3.0, -4.0], rest[2, 0], [0.0, 0.0]]))
    got = np.asarray(templates.start_curve(jnp.asarray(rest), name, jnp.asarray(starts)))  # batched (4, T, 2)
    for s, g in zip(starts, got):
        want = start_predictions(rest.astype(np.float64), s.astype(np.float64))[name]
        np.testing.assert_allclose(g, move_start(want, s.astype(np.float64)), atol=2e-4)  # a no-op but for start_pair


@pytest.mark.parametrize("shape, fold", [("Worm", 2), ("BendedLine", 6), ("heee", 0), ("GShape", 3)])
def test_ties_between_demos_are_broken_as_the_numpy_reference_does(shape, fold):
    """Folds where demos start at one point (Worm: two training demos 0.32501 from the held-out start) or
    several pairs pass equally near it: float32 distances alone would pick another demo than float64."""
    pos = lasa.load(shape).pos
    rest = pos[[j for j in range(7) if j != fold]]
    for name in ("shifted_nearest", "start_pair"):
        got = np.asarray(templates.start_curve(jnp.asarray(rest, jnp.float32), name,
                                               jnp.asarray(pos[fold, 0], jnp.float32)))
        np.testing.assert_allclose(got, move_start(start_predictions(rest, pos[fold, 0])[name], pos[fold, 0]), atol=2e-3)


def test_drawing_is_the_predictor_and_a_push_stays_pushed():
    train = POS[[0, 1, 3, 4, 5, 6]]
    pol, par, predictor = templates.template_policy(train, "inner_prior")
    assert predictor == choose_start_predictor(train)
    drawn = np.asarray(rollout(pol, par, jnp.asarray(POS[2, 0], jnp.float32), 21))  # 1 + 21 · 48 points
    want = move_start(start_predictions(train, POS[2, 0])[predictor], POS[2, 0])
    np.testing.assert_allclose(drawn[:1000], want, atol=2e-3)
    np.testing.assert_allclose(drawn[1000:], np.repeat(want[-1:], 9, 0), atol=2e-3)  # held past the end
    out = push_metrics(pol, par, POS[2:3], radii=(2.0, 5.0), n_angles=4)
    for v in out["by"].values():  # every later point moved by the push: 1 to float32 rounding
        assert v["rho_tail_median"] == pytest.approx(1.0, abs=1e-3)
        assert v["rho_end_median"] == pytest.approx(1.0, abs=1e-3)


def test_template_run_scores_as_a_pipeline_run():
    from esl_mjx.learn.config import EvaluationConfig

    ev = EvaluationConfig(noise_scales=(0.0,), latency_repeats=1, start_radii=(), push_radii=(5.0,), push_angles=2)
    m = templates.template_run("shifted_mean", "S", "heldout", 2, ev)
    train = POS[[0, 1, 3, 4, 5, 6]]
    from frechet_reference import frechet_reference

    ref = frechet_reference(start_predictions(train, POS[2, 0])["shifted_mean"], POS[2])
    assert m["frechet_mean"] == pytest.approx(ref, rel=1e-3) and m["steps"] == 0
    assert (m["model"], m["predictor"], m["fold"], m["scored_demos"]) == ("shifted_mean", "shifted_mean", 2, [2])
    assert m["push"]["by"]["r5_q5"]["rho_tail_median"] == pytest.approx(1.0, abs=1e-3)
    assert m["convergence"]["final_distance_mean"] < 1.0  # LASA demos end at the origin, so does their mean
    with pytest.raises(InvalidConfigError, match="template 'median'"):
        templates.template_policy(train, "median")
