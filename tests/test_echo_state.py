import warnings

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.models.echo_state import contraction, converges
from esl_mjx.models.reservoir import build_reservoir, ell_to_dense


def _inputs(t=300):
    return jnp.stack([jnp.sin(jnp.arange(t) / 10), jnp.cos(jnp.arange(t) / 7)], -1)


def test_paper_settings_converge():
    res = build_reservoir(0, n=300, p=0.05, spectral_radius=0.2, leak=0.25, input_scale=0.1)
    assert converges(res, _inputs(), jax.random.key(0), tol=1e-4)


def test_large_radius_does_not_converge():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = build_reservoir(0, n=300, p=0.05, spectral_radius=3.0, leak=0.25, input_scale=0.1)
    assert not converges(res, _inputs(), jax.random.key(0), tol=1e-2)


def test_contraction_matches_python_loop():
    res = build_reservoir(1, n=50, p=0.2, spectral_radius=0.5, leak=0.5)
    w, win = np.asarray(ell_to_dense(res.w)), np.asarray(res.w_in)
    u = np.asarray(_inputs(20))
    x, y = np.ones(50) * 0.5, -np.ones(50) * 0.5
    ref = [np.linalg.norm(x - y)]
    for k in range(20):
        x = 0.5 * x + 0.5 * np.tanh(win @ u[k] + w @ x)
        y = 0.5 * y + 0.5 * np.tanh(win @ u[k] + w @ y)
        ref.append(np.linalg.norm(x - y))
    np.testing.assert_allclose(contraction(res, u, jnp.full(50, 0.5), jnp.full(50, -0.5)), ref, rtol=1e-4, atol=1e-6)
