"""Reservoir values chosen without the scored demo: the grid search nested in leave-one-demo-out.

For outer fold k (demo k held out, the normaliser fitted on the other six as the pipeline does),
every grid point (spectral radius S, leak α, input scale s) and ridge penalty λ gets the inner score

    score_k(S, α, s, λ) = (1/6) Σ_{j ≠ k} Fréchet(draw_j, demo_j),

where draw_j is demo j drawn closed loop from its start by the ridge readout fitted on the other
five training demos (windows and noisy copies as :func:`esl_mjx.learn.pipeline.fit_esn_readout`
makes them, the copies drawn once per outer fold: :func:`_fold_fits`). The argmin is refitted on all six and draws demo k: the nested held-out score. The
scored demo never enters a choice. A ridge ESN is the ESL's warm start (f_θ and the MLP branch
start at zero), so this is also ``esl_cv`` with its reservoir values nested, not taken from the
grid on all of S's demos. The λ axis is vectorised as in :mod:`esl_mjx.learn.grid_search`.

>>> nested_choice({"0.5,0.75,2.0,1.0": 3.0, "0.95,0.75,2.0,10.0": 2.5})
(0.95, 0.75, 2.0, 10.0)
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from esl_mjx.data import lasa, metrics
from esl_mjx.data.windows import fit_normaliser, noisy_copies, normalise
from esl_mjx.learn.config import NOISE_COPIES, RunConfig
from esl_mjx.learn.grid_search import dual_ridge_path, grid_esns, with_readout
from esl_mjx.learn.policies import make_policy
from esl_mjx.learn.protocol import split
from esl_mjx.learn.rollout import n_queries, rollout
from esl_mjx.models.esn import harvest_states

__all__ = ["NESTED_GRID", "nested_choice", "nested_fold"]

# Around the values the grid on S's 7 demos chose (ESL 0.95 / 0.75 / 2.0, ESN 0.5 / 0.75 / 2.0), and the
# warm start's λ grid of esl_cv: 3 x 3 x 2 reservoirs x 5 λ (input scale 0.5 of the full grid left out for CPU time).
NESTED_GRID = dict(spectral_radius=(0.5, 0.8, 0.95), leak=(0.5, 0.75, 1.0), input_scale=(1.0, 2.0),
                   ridge=(0.1, 1.0, 10.0, 100.0, 1000.0))


def _key(sr, leak, s_in, lam) -> str:
    return f"{sr:g},{leak:g},{s_in:g},{lam:g}"


def nested_choice(scores: dict[str, float]) -> tuple[float, ...]:
    """The grid point ``(S, α, s, λ)`` of the lowest inner score (keys ``"S,α,s,λ"``)."""
    return tuple(float(v) for v in min(scores, key=lambda k: (scores[k], k)).split(","))


def _fold_fits(model, cfg: RunConfig, demos: np.ndarray, norm, lams) -> tuple[jax.Array, jax.Array]:
    """Readouts (F, L, N, K) and biases (F, L, K): for each demo j of ``demos`` (D, T, 2) the fits on the
    others (F = D inner folds), then the fit on all of them (the last), every λ of ``lams``.

    The teacher-forced states and their noisy copies are harvested once; each inner fold's dual ridge
    system is the Gram matrix of all rows without demo j's rows (its windows and their copies), solved
    for every λ by one eigendecomposition, so the copies' noise is one draw for all folds.
    """
    win = cfg.windows(normalise(jnp.asarray(demos, jnp.float32), norm))
    inputs, targets = noisy_copies(win.inputs, win.targets, cfg.data.input_noise, cfg.data.noise_from_window,
                                   NOISE_COPIES, cfg.seed)  # (C·D, W, 2): copy-major, demo-minor
    xs = np.asarray(harvest_states(model, inputs)[:, cfg.readout.washout:], np.float64)  # (C·D, W', N)
    ys = np.asarray(targets[:, cfg.readout.washout:], np.float64).reshape(*xs.shape[:2], -1)
    demo = np.broadcast_to(np.tile(np.arange(len(demos)), len(inputs) // len(demos))[:, None], xs.shape[:2]).ravel()
    xa = np.concatenate([xs.reshape(-1, xs.shape[-1]), np.ones((demo.size, 1))], axis=1)
    y = ys.reshape(demo.size, -1)
    gram = xa @ xa.T
    keeps = [demo != j for j in [*range(len(demos)), None]]
    w = np.stack([dual_ridge_path(xa[k], gram[np.ix_(k, k)], y[k], lams) for k in keeps])  # (F, L, N+1, K)
    return jnp.asarray(w[..., :-1, :], jnp.float32), jnp.asarray(w[..., -1, :], jnp.float32)


def nested_fold(base: RunConfig, k: int, grid: dict = NESTED_GRID, log=print) -> dict:
    """Outer fold ``k`` of ``base``'s shape: every grid point's inner score, the choice, its held-out score.

    ``base`` gives the shape, seed, windows, input noise and reservoir size; its reservoir values and λ
    are replaced by the grid's. Returns ``{"fold", "inner": {"S,α,s,λ": score}, "heldout": {...: score},
    "chosen": {...}, "chosen_inner", "chosen_heldout"}`` (held-out scores of every point are kept to show
    what the choice missed; none is used to choose).
    """
    data = lasa.load(base.shape)
    train_idx, scored_idx = split("heldout", k, data.pos.shape[0])
    train_pos, scored = data.pos[list(train_idx)], data.pos[list(scored_idx)]
    norm = fit_normaliser(train_pos)
    lams = tuple(grid["ridge"])
    frechet_b = jax.jit(jax.vmap(jax.vmap(metrics.frechet, in_axes=(0, None)), in_axes=(0, 0)))
    draw = None
    inner, heldout = {}, {}
    for cfg, graphdef, trainable, fixed in grid_esns(base, grid):
        sr, leak, s_in = cfg.reservoir.spectral_radius, cfg.reservoir.leak, cfg.reservoir.input_scale
        t0 = time.perf_counter()
        model = nnx.merge(graphdef, trainable, fixed)
        if draw is None:  # one compiled drawing for every reservoir: the parameters are its arguments
            policy = make_policy(cfg, graphdef)
            q = n_queries(data.pos.shape[1], policy.stride)

            def one(params, kern, bias, start):
                return rollout(policy, {**params, "trainable": with_readout(params["trainable"], kern, bias)}, start, q)
            # (F folds, L λ) readouts, one start per fold -> (F, L, T', 2)
            draw = jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0, 0, None)), in_axes=(None, 0, 0, 0)))
        params = {"trainable": trainable, "fixed": fixed, "norm": norm}
        kern, bias = _fold_fits(model, cfg, train_pos, norm, lams)  # 6 inner folds, then the outer refit
        demos = np.concatenate([train_pos, scored])  # demo j for inner fold j, then demo k
        fr = np.asarray(frechet_b(draw(params, kern, bias, jnp.asarray(demos[:, 0])), jnp.asarray(demos)))
        fr = np.where(np.isfinite(fr), fr, np.inf)  # (F + 1, L)
        for i, lam in enumerate(lams):
            inner[_key(sr, leak, s_in, lam)] = float(fr[:-1, i].mean())
            heldout[_key(sr, leak, s_in, lam)] = float(fr[-1, i])
        log(f"fold {k} S={sr:g} a={leak:g} s={s_in:g}: inner best {fr[:-1].mean(0).min():.3f} "
            f"({time.perf_counter() - t0:.1f} s)")
    chosen = nested_choice(inner)
    key = _key(*chosen)
    return {"fold": k, "inner": inner, "heldout": heldout, "chosen_inner": inner[key], "chosen_heldout": heldout[key],
            "chosen": dict(zip(("spectral_radius", "leak", "input_scale", "ridge"), chosen))}
