"""Least squares at full precision: the ridge fit against a float64 oracle, and the products that
consume its solution compiled at HIGHEST precision (a GPU's default TF32 breaks a λ-1e-8 readout:
docs/environment.md, "TF32"). On the CPU every float32 product is exact-float32 whatever its
precision flag, so the second check reads the flag in the lowered program instead."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data.windows import Normaliser
from esl_mjx.learn.config import ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.models import esn
from esl_mjx.learn.policies import init_policy

TINY = dict(hidden=8, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
NORM = Normaliser(jnp.zeros(2), jnp.asarray(1.0))


@pytest.mark.parametrize("path", ["host", "device", "device_blocks"])
def test_ridge_matches_float64_lstsq_on_an_ill_conditioned_problem(path, monkeypatch):
    # host: float64 NumPy; device: the JAX float64 path a GPU takes (here on the CPU backend), its
    # primal Gram in one block or accumulated over uneven blocks of 150 rows
    rng = np.random.default_rng(0)
    base = rng.normal(size=(400, 8))
    x = base @ rng.normal(size=(8, 60)) + 1e-6 * rng.normal(size=(400, 60))  # rank ~8, cond ~1e6
    y = rng.normal(size=(400, 5))
    lam = 1e-8
    if path == "device_blocks":
        monkeypatch.setattr(esn, "ROW_CHUNK", 150)
    w, b = esn.ridge_path(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), (lam,), on_device=path != "host")[0]
    xa = np.concatenate([x.astype(np.float32).astype(np.float64), np.ones((400, 1))], 1)
    # the same minimiser, by an augmented least-squares problem [X; sqrt(λ) I] W = [Y; 0]
    aug = np.concatenate([xa, np.sqrt(lam) * np.eye(61)])
    ref = np.linalg.lstsq(aug, np.concatenate([y.astype(np.float32), np.zeros((61, 5))]), rcond=None)[0]
    fit, fit_ref = xa @ np.concatenate([w, b[None]]), xa @ ref
    # float64 normal equations lose ~cond² eps ≈ 1e-4 of the scale here; a float32 (or TF32) solve loses all of it
    np.testing.assert_allclose(fit, fit_ref, atol=1e-3 * np.abs(fit_ref).max())


def _dots(lowered_text: str) -> list[str]:
    return [line for line in lowered_text.splitlines() if "dot_general" in line]


@pytest.mark.parametrize("model,readout", [("esn", "mlp"), ("esl", "linear+mlp")])
def test_ridge_readout_and_input_products_compile_at_highest(model, readout):
    cfg = RunConfig(model=model, readout=ReadoutConfig(kind=readout), **TINY)
    policy, params, _ = init_policy(cfg, NORM)
    carry = policy.init_carry(params, (1,))
    text = jax.jit(policy.policy_step).lower(params, carry, jnp.zeros((1, 2))).as_text()
    dots = _dots(text)
    n = cfg.reservoir.n_nodes
    # W_in u (contracting the input's 2) and the linear readout (contracting the state's N -> 96)
    full = [d for d in dots if "HIGHEST" in d]
    assert len(full) >= 2, "\n".join(dots)
    readout_dots = [d for d in dots if re.search(rf"tensor<1x{n}xf32>.*tensor<{n}x96xf32>", d)]
    assert readout_dots and all("HIGHEST" in d for d in readout_dots), "\n".join(dots)


def test_device_ridge_path_is_the_host_one_at_every_lambda():
    # The primal (rows > nodes, uneven blocks) and the dual (rows < nodes), λ = 0 included: the same
    # fits as float64 NumPy to well within float32's rounding of the states.
    rng = np.random.default_rng(1)
    for rows, nodes in ((700, 90), (60, 150)):
        x = (rng.normal(size=(rows, 6)) @ rng.normal(size=(6, nodes)) + 1e-2 * rng.normal(size=(rows, nodes)))
        x, y = x.astype(np.float32), rng.normal(size=(rows, 3)).astype(np.float32)
        xa = np.concatenate([x.astype(np.float64), np.ones((rows, 1))], 1)
        lams = (0.0, 1e-6, 1.0, 100.0)
        host = esn.ridge_path(x, y, lams, on_device=False)
        dev = esn._ridge_path_on_device(jnp.asarray(x), jnp.asarray(y), lams, rows=256)
        for lam, (wh, bh), (wd, bd) in zip(lams, host, dev):
            assert wd.dtype == np.float64 and wd.shape == (nodes, 3) and bd.shape == (3,)
            fh, fd = xa @ np.concatenate([wh, bh[None]]), xa @ np.concatenate([wd, bd[None]])
            np.testing.assert_allclose(fd, fh, atol=1e-6 * np.abs(fh).max(), err_msg=f"{rows}x{nodes}, λ {lam}")
