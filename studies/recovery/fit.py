"""Ridge readouts of one outer fold under every setting, with their inner-fold scores.

The rows of a ridge fit are additive over training demos: with ``X_g`` the states of demo ``g``'s
windows and copies (a bias column appended) and ``Y_g`` their targets, the inner fold that leaves
demo ``j`` out and the outer fit solve the normal equations of the rows they keep. Two exact forms,
whichever system is smaller (:func:`ridge_fits`):

* primal, ``N + 1`` unknowns per output: each demo's block ``(G_g, R_g) = (X_gᵀ X_g, X_gᵀ Y_g)`` is
  formed once per setting, the inner fold solves ``(G − G_j + λ I) W = R − R_j`` and the outer fit
  ``(G + λ I) W = R``;
* dual, one unknown per row (fewer rows than ``N + 1``): ``K = X Xᵀ`` of all rows is formed once, the
  inner fold's system is its principal submatrix, ``W = X₋ⱼᵀ (K₋ⱼ + λ I)⁻¹ Y₋ⱼ``.

Both give the minimiser of :func:`esl_mjx.models.esn.ridge` (bias regularised too) on those rows, up
to rounding (``tests/test_recovery_study.py``). Every copy of a demo is drawn from that demo alone (its
noise from a key of the demo's index), so an inner fold and the outer fit see the same copies of it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from esl_mjx.data import lasa
from esl_mjx.data.windows import WINDOW, CHUNK, fit_normaliser, make_windows, normalise
from esl_mjx.learn.corrective import corrective_windows, push_plan
from esl_mjx.learn.policies import init_policy
from esl_mjx.learn.protocol import split
from esl_mjx.models.esn import harvest
from train.configs import get_config

from studies.recovery.recipes import COPIES, LAMBDAS, NOISE_COPIES, PUSH_WINDOWS, Setting

__all__ = ["OuterFold", "demo_rows", "ridge_fits", "with_readout", "setting_readouts"]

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

    def states(self, inputs) -> jax.Array:
        """Teacher-forced states (B, W, N) of normalised window inputs (B, W, 2)."""
        states = (self.params["trainable"], self.params["fixed"])
        return harvest(self.graphdef, states, jnp.asarray(inputs, jnp.float32))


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


@jax.jit
def _device_cho_solve(a, rhs, lam):
    a = a + lam * jnp.eye(a.shape[0], dtype=a.dtype)
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), rhs)


def _cho_solve(a: np.ndarray, rhs: np.ndarray, lam: float) -> np.ndarray:
    """``(a + λ I)⁻¹ rhs`` in float64 (Cholesky; ``a`` is not modified): LAPACK on a CPU backend, else on
    the accelerator (its float64 units factor a 5001-unknown system far faster than the host)."""
    if jax.default_backend() == "cpu":
        a = a + lam * np.eye(a.shape[0])
        w = scipy.linalg.cho_solve(scipy.linalg.cho_factor(a, overwrite_a=True, check_finite=False), rhs,
                                   check_finite=False)
    else:
        with jax.enable_x64(True):
            w = np.asarray(_device_cho_solve(jnp.asarray(a), jnp.asarray(rhs), jnp.float64(lam)))
    if not np.isfinite(w).all():
        raise FloatingPointError(f"ridge solve at λ {lam} is not finite")
    return w


def _split(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return w[:-1].astype(np.float32), w[-1].astype(np.float32)


def ridge_fits(xs, ys, lams=LAMBDAS, inner_folds: bool = True) -> dict[str, Any]:
    """Readouts of rows ``xs[g]`` (R_g, N) → ``ys[g]`` (R_g, K), one pair per demo g:
    ``{"inner": {λ: [(w, b) fitted without demo j, j = 0..]}, "outer": {λ: (w, b) of all rows}}``
    (``inner_folds=False``: "inner" empty), in the primal or the dual form (module docstring),
    whichever has fewer unknowns."""
    xa = [np.concatenate([np.asarray(x, np.float64), np.ones((len(x), 1))], axis=1) for x in xs]
    ys = [np.asarray(y, np.float64) for y in ys]
    sizes, n = np.array([len(x) for x in xa]), xa[0].shape[1]
    if sizes.sum() >= n:  # primal: per-demo Gram blocks, the inner fold's is the total less one
        blocks = [(x.T @ x, x.T @ y) for x, y in zip(xa, ys)]
        gram, rhs = sum(b[0] for b in blocks), sum(b[1] for b in blocks)
        fit = lambda j, lam: (_cho_solve(gram, rhs, lam) if j is None
                              else _cho_solve(gram - blocks[j][0], rhs - blocks[j][1], lam))
        path = lambda j: [fit(j, lam) for lam in lams]
    else:  # dual: one row Gram; the inner fold's system is its principal submatrix
        x, y = np.concatenate(xa), np.concatenate(ys)
        k, ends = x @ x.T, np.cumsum(sizes)

        def path(j):  # W = Xᵀ α with α zero on the left-out rows: one product serves every λ
            keep = np.ones(len(x), bool)
            if j is not None:
                keep[ends[j] - sizes[j]:ends[j]] = False
            kj = k[np.ix_(keep, keep)]
            alphas = np.zeros((len(x), len(lams) * y.shape[1]))
            alphas[keep] = np.concatenate([_cho_solve(kj, y[keep], lam) for lam in lams], axis=1)
            return np.split(x.T @ alphas, len(lams), axis=1)
    inner = {}
    if inner_folds:
        per_fold = [path(j) for j in range(len(xa))]
        inner = {lam: [_split(per_fold[j][i]) for j in range(len(xa))] for i, lam in enumerate(lams)}
    return {"inner": inner, "outer": {lam: _split(w) for lam, w in zip(lams, path(None))}}


def with_readout(params: dict, w, b) -> dict:
    """``params`` with the linear path of g_θ replaced by ``(w, b)`` (everything else shared)."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(params["trainable"])
    new = {KERNEL: jnp.asarray(w), BIAS: jnp.asarray(b)}
    vals = [new.get(jax.tree_util.keystr(p), leaf) for p, leaf in leaves]
    return {**params, "trainable": jax.tree_util.tree_unflatten(treedef, vals)}


def setting_readouts(fold: OuterFold, setting: Setting, inner_folds: bool = True, lams=LAMBDAS) -> dict[str, Any]:
    """Every λ's readout of ``setting``: ``{"inner": {λ: [(w, b) of inner fold j, j = 0..5]},
    "outer": {λ: (w, b)}, "rows": rows per demo}`` (``inner_folds=False``: "inner" empty)."""
    xs, ys = [], []
    for g in range(fold.train_pos.shape[0]):
        x, y, m = demo_rows(fold, setting, g)
        m = np.asarray(m).reshape(-1)
        xs.append(np.asarray(fold.states(x)).reshape(m.size, -1)[m])
        ys.append(np.asarray(y).reshape(m.size, -1)[m])
    return {**ridge_fits(xs, ys, lams, inner_folds), "rows": [len(x) for x in xs]}
