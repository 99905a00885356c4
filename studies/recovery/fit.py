"""Ridge readouts of one outer fold under every setting, with their inner-fold scores.

The rows of a ridge fit are additive over training demos: ``G = Σ_g X_gᵀ X_g`` (``X_g`` the
states of demo ``g``'s windows and copies, a bias column appended) and ``R = Σ_g X_gᵀ Y_g``. So
each demo's block ``(G_g, R_g)`` is formed once per setting, the inner fold that leaves demo ``j``
out solves ``(G − G_j + λ I) W = R − R_j`` and the outer fit ``(G + λ I) W = R``: the minimiser of
:func:`esl_mjx.models.esn.ridge` (bias regularised too) on those rows, up to rounding
(``tests/test_recovery_study.py``). Every copy of a demo is drawn from that demo alone (its noise
from a key of the demo's index), so an inner fold and the outer fit see the same copies of it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from esl_mjx.data import lasa
from esl_mjx.data.windows import WINDOW, CHUNK, fit_normaliser, make_windows, normalise
from esl_mjx.learn.corrective import corrective_windows, push_plan
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.protocol import split
from esl_mjx.models.esn import harvest_states
from train.configs import get_config

from studies.recovery.recipes import COPIES, LAMBDAS, NOISE_COPIES, PUSH_WINDOWS, Setting

__all__ = ["OuterFold", "demo_rows", "gram_block", "solve", "with_readout", "setting_readouts"]

KERNEL, BIAS = "['readout']['linear']['kernel'].value", "['readout']['linear']['bias'].value"


@dataclasses.dataclass
class OuterFold:
    """Held-out fold ``k`` of ``shape``: its six training demos, their normaliser and the ESL at step 0."""

    shape: str
    k: int
    seed: int = 0
    n_nodes: int | None = None  # None: the config's 5000 (smaller only for smoke tests)

    def __post_init__(self):
        data = lasa.load(self.shape)
        self.name, self.dt, self.pos = data.name, data.dt, np.asarray(data.pos, np.float32)
        self.train_idx, _ = split("heldout", self.k, self.pos.shape[0])
        self.train_pos = self.pos[list(self.train_idx)]
        self.demo = self.pos[self.k]
        self.norm = fit_normaliser(self.train_pos)
        cfg = get_config("esl", self.shape, self.seed)
        cfg = dataclasses.replace(cfg, protocol="heldout", fold=self.k,
                                  optimiser=dataclasses.replace(cfg.optimiser, steps=0))
        if self.n_nodes:
            cfg = dataclasses.replace(cfg, reservoir=dataclasses.replace(cfg.reservoir, n_nodes=self.n_nodes))
        self.cfg = cfg
        self.policy, self.params, self.graphdef = init_policy(cfg, self.norm)
        graphdef = self.graphdef
        self._harvest = jax.jit(lambda tr, fx, u: harvest_states(nnx.merge(graphdef, tr, fx), u))

    def states(self, inputs) -> jax.Array:
        """Teacher-forced states (B, W, N) of normalised window inputs (B, W, 2)."""
        return self._harvest(self.params["trainable"], self.params["fixed"], jnp.asarray(inputs, jnp.float32))


def demo_rows(fold: OuterFold, setting: Setting, g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window inputs (B, W, 2), flat targets (B, W, 96) and the mask (B, W) of the rows that training
    demo ``g`` (an index into ``fold.train_pos``) gives under ``setting``: its windows, its 8 noisy copies
    (noise from window 1, drawn from a key of the demo's index in the shape), 8 more at ``extra_noise``
    and its corrective copies."""
    d = normalise(jnp.asarray(fold.train_pos[g:g + 1]), fold.norm)  # (1, T, 2)
    w = make_windows(d, WINDOW, stride=CHUNK, n_windows=setting.n_windows)
    key = jax.random.fold_in(jax.random.key(fold.seed), int(fold.train_idx[g]))
    step = (jnp.arange(setting.n_windows) >= 1)[None, :, None]
    noisy = [w.inputs + step * setting.noise * jax.random.normal(k, w.inputs.shape, w.inputs.dtype)
             for k in jax.random.split(key, NOISE_COPIES)]
    if setting.extra_noise > 0:  # a second stream of the demo's key: the first 8 copies stay those of `noise`
        noisy += [w.inputs + step * setting.extra_noise * jax.random.normal(k, w.inputs.shape, w.inputs.dtype)
                  for k in jax.random.split(jax.random.fold_in(key, 1), NOISE_COPIES)]
    inputs = [np.asarray(w.inputs), *map(np.asarray, noisy)]
    targets = [np.asarray(w.targets)] * (1 + len(noisy))
    mask = [np.ones((1 + len(noisy), setting.n_windows), bool)]
    if setting.push_radius > 0:
        windows, offsets = push_plan(COPIES, PUSH_WINDOWS, setting.push_radius / float(fold.norm.scale))
        cw, cm = corrective_windows(np.asarray(d), windows, offsets, setting.half_life, setting.n_windows)
        inputs.append(np.asarray(cw.inputs))
        targets.append(np.asarray(cw.targets))
        mask.append(cm)
    x = np.concatenate(inputs)
    y = np.concatenate(targets).reshape(x.shape[0], setting.n_windows, -1)
    return x, y, np.concatenate(mask)


def gram_block(states, targets, mask) -> tuple[jax.Array, jax.Array]:
    """``(Xₐᵀ Xₐ, Xₐᵀ Y)`` in float64 of the masked rows (Xₐ: the states with a ones column)."""
    m = np.asarray(mask).reshape(-1)
    x = jnp.asarray(states).reshape(-1, states.shape[-1])[m]
    y = jnp.asarray(targets).reshape(-1, targets.shape[-1])[m]
    with jax.enable_x64(True):
        xa = jnp.concatenate([x.astype(jnp.float64), jnp.ones((x.shape[0], 1), jnp.float64)], axis=1)
        return xa.T @ xa, xa.T @ y.astype(jnp.float64)


@jax.jit
def _solve(gram, rhs, lam):
    a = gram + lam * jnp.eye(gram.shape[0], dtype=gram.dtype)
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), rhs)


def solve(gram, rhs, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """``(W (N, K), b (K,))`` of ``(gram + λ I) [W; b] = rhs`` (Cholesky, float64), as float32."""
    with jax.enable_x64(True):
        w = np.asarray(_solve(gram, rhs, jnp.float64(lam)))
    if not np.isfinite(w).all():
        raise FloatingPointError(f"ridge solve at λ {lam} is not finite")
    return w[:-1].astype(np.float32), w[-1].astype(np.float32)


def with_readout(params: dict, w, b) -> dict:
    """``params`` with the linear path of g_θ replaced by ``(w, b)`` (everything else shared)."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(params["trainable"])
    new = {KERNEL: jnp.asarray(w), BIAS: jnp.asarray(b)}
    vals = [new.get(jax.tree_util.keystr(p), leaf) for p, leaf in leaves]
    return {**params, "trainable": jax.tree_util.tree_unflatten(treedef, vals)}


def setting_readouts(fold: OuterFold, setting: Setting, inner_folds: bool = True, lams=LAMBDAS) -> dict[str, Any]:
    """Every λ's readout of ``setting``: ``{"inner": {λ: [(w, b) of inner fold j, j = 0..5]},
    "outer": {λ: (w, b)}, "rows": rows per demo}`` (``inner_folds=False``: "inner" empty)."""
    blocks, rows = [], []
    for g in range(fold.train_pos.shape[0]):
        x, y, m = demo_rows(fold, setting, g)
        blocks.append(gram_block(fold.states(x), y, m))
        rows.append(int(m.sum()))
    with jax.enable_x64(True):
        gram = sum(b[0] for b in blocks)
        rhs = sum(b[1] for b in blocks)
        inner = {lam: [solve(gram - gj, rhs - rj, lam) for gj, rj in blocks] for lam in lams} if inner_folds else {}
        outer = {lam: solve(gram, rhs, lam) for lam in lams}
    return {"inner": inner, "outer": outer, "rows": rows}
