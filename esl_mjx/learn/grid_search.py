"""Reservoir hyperparameter grid search (paper, Sec. 4.2.1 and App. C: "a grid search over candidate sets").

For every (spectral radius S, leak α, input scale s) the reservoir is built from the seed,
the ESN readout is fitted in closed form for every ridge penalty λ of the grid, and each
fitted ESN draws all demos closed loop from their start points (the table's protocol); the
score is the mean Fréchet distance. The λ axis is vectorised (``vmap`` over stacked
readouts: one compiled drawing for all λ of a reservoir). The ESN's closed form makes the
whole grid cost seconds per reservoir, so this is the search for the *reservoir* values of
both reservoir models (docs/results/esl_recipe.md, "Reservoir hyperparameter search").
:func:`grid_search_report` is the whole command ``python -m train.grid``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from esl_mjx.data import lasa, metrics
from esl_mjx.data.windows import fit_normaliser, noisy_copies, normalise
from esl_mjx.learn.config import NOISE_COPIES, RunConfig
from esl_mjx.learn.rollout import n_queries, rollout
from esl_mjx.models.esn import build_esn, harvest_states, ridge_path as esn_ridge_path, spectral_ridge
from esl_mjx.models.policy import split_model
from esl_mjx.learn.policies import make_policy
from esl_mjx.models.reservoir import Reservoir, build_reservoir

__all__ = ["GRID", "SMALL_GRID", "ridge_path", "dual_ridge_path", "esn_grid_search", "grid_esns", "with_readout", "grid_search_report"]

# The candidate sets of every axis; SMALL_GRID (2 x 2 x 2 x 3) keeps the command quick in tests.
GRID = dict(spectral_radius=(0.2, 0.5, 0.8, 0.95), leak=(0.25, 0.5, 0.75, 1.0), input_scale=(0.1, 0.5, 1.0, 2.0),
            ridge=(1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0))
SMALL_GRID = dict(spectral_radius=(0.2, 0.8), leak=(0.25, 1.0), input_scale=(0.1, 1.0), ridge=(1e-6, 1e-3, 1.0))


def ridge_path(x: np.ndarray, y: np.ndarray, lams) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`esl_mjx.models.esn.ridge` for every λ of ``lams`` from one Gram matrix and one
    eigendecomposition (dual form, samples < features): the same minimisers, ~len(lams)x cheaper.
    """
    xa = np.concatenate([np.asarray(x, np.float64), np.ones((x.shape[0], 1))], axis=1)
    if xa.shape[0] >= xa.shape[1]:
        return esn_ridge_path(x, y, lams)
    return [(w[:-1], w[-1]) for w in dual_ridge_path(xa, xa @ xa.T, np.asarray(y, np.float64), lams)]


def dual_ridge_path(xa: np.ndarray, gram: np.ndarray, y: np.ndarray, lams) -> np.ndarray:
    """``[W; b] = Xₐᵀ (G + λ I)⁻¹ Y`` for every λ from one eigendecomposition of the Gram matrix
    ``G = Xₐ Xₐᵀ`` of the rows ``xa`` (S, N+1), bias column included (:func:`~esl_mjx.models.esn.spectral_ridge`):
    (L, N+1, K), float64."""
    return np.stack([xa.T @ a for a in spectral_ridge(gram, y, lams)])


def esn_grid_search(base: RunConfig, grid: dict = GRID, log=print) -> list[dict]:
    """Scores of every grid point for ``base`` (an ``esn`` config: shape, seed, windows, noise).

    The matrix ``W`` depends on (seed, S) only, so it is built once per S; ``W_in`` of scale
    ``s`` is ``s`` times that of scale 1 (the same draw). Returns dicts
    ``{spectral_radius, leak, input_scale, ridge, frechet}`` sorted best first.
    """
    data = lasa.load(base.shape)
    norm = fit_normaliser(data.pos)
    demos = jnp.asarray(data.pos, jnp.float32)
    win = base.windows(normalise(demos, norm))
    inputs, targets = noisy_copies(win.inputs, win.targets, base.data.input_noise, base.data.noise_from_window,
                                   NOISE_COPIES, base.seed)  # the same copies as esl_mjx.learn.pipeline.fit_esn_readout
    lams = tuple(grid["ridge"])
    rows = []
    frechet_b = jax.jit(jax.vmap(jax.vmap(metrics.frechet), in_axes=(0, None)))
    t0 = time.perf_counter()
    for cfg, graphdef, trainable, fixed in grid_esns(base, grid):
        sr, leak, s_in = cfg.reservoir.spectral_radius, cfg.reservoir.leak, cfg.reservoir.input_scale
        policy = make_policy(cfg, graphdef)
        params = {"trainable": trainable, "fixed": fixed, "norm": norm}
        model = nnx.merge(graphdef, trainable, fixed)
        xs = harvest_states(model, inputs)[:, cfg.readout.washout:]
        ys = targets[:, cfg.readout.washout:].reshape(*xs.shape[:2], -1)
        fits = ridge_path(np.asarray(xs).reshape(-1, xs.shape[-1]), np.asarray(ys).reshape(-1, ys.shape[-1]), lams)
        kern = jnp.asarray(np.stack([w for w, _ in fits]), jnp.float32)
        bias = jnp.asarray(np.stack([b for _, b in fits]), jnp.float32)
        q = n_queries(demos.shape[1], policy.stride)

        def draw(kern, bias, params=params, policy=policy):
            return rollout(policy, {**params, "trainable": with_readout(params["trainable"], kern, bias)}, demos[:, 0], q)
        preds = jax.jit(jax.vmap(draw))(kern, bias)  # (L, D, T', 2): every λ at once
        fr = np.asarray(frechet_b(preds, demos)).mean(-1)
        fr = np.where(np.isfinite(fr), fr, np.inf)
        for lam, f in zip(lams, fr):
            rows.append(dict(spectral_radius=sr, leak=leak, input_scale=s_in, ridge=lam, frechet=float(f)))
        best = int(np.argmin(fr))
        log(f"S={sr} a={leak} s_in={s_in}: best ridge {lams[best]:g} Fréchet {fr[best]:.3f} "
            f"({time.perf_counter() - t0:.1f} s)")
        t0 = time.perf_counter()
    return sorted(rows, key=lambda r: r["frechet"])


def grid_esns(base: RunConfig, grid: dict):
    """Every (S, α, s) of ``grid`` in turn: ``(cfg, graphdef, trainable, fixed)`` of its ESN (``base``
    with those values). ``W`` depends on (seed, S) only, so it is built once per S; ``W_in`` of scale
    ``s`` is ``s`` times that of scale 1, the same draw as :func:`build_reservoir` makes at scale ``s``."""
    for sr in grid["spectral_radius"]:
        r = base.reservoir
        base_res = build_reservoir(base.seed, r.n_nodes, r.connectivity, spectral_radius=sr, leak=1.0,
                                   input_scale=1.0, weight_range=r.weight_range, topology=r.topology)
        for leak, s_in in itertools.product(grid["leak"], grid["input_scale"]):
            cfg = dataclasses.replace(base, model="esn", reservoir=dataclasses.replace(r, spectral_radius=sr, leak=leak,
                                                                                       input_scale=s_in))
            res = Reservoir(base_res.w, base_res.w_in * s_in, jnp.asarray(leak, jnp.float32))
            yield (cfg, *split_model(build_esn(res)))


def with_readout(trainable, kern: jax.Array, bias: jax.Array):
    """A copy of an ESN's trainable state with the linear readout ``(kern, bias)`` (traceable)."""
    t = jax.tree.map(lambda a: a, trainable)
    t["readout"]["linear"]["kernel"] = t["readout"]["linear"]["kernel"].replace(kern)
    t["readout"]["linear"]["bias"] = t["readout"]["linear"]["bias"].replace(bias)
    return t


def grid_search_report(base: RunConfig, grid: dict = GRID, out: str | os.PathLike | None = None,
                       log=print) -> list[dict]:  # fmt: skip
    """:func:`esn_grid_search` of ``base``, written to ``out`` (JSON: shape, seed, grid, every score,
    atomically) when given; returns the rows, best first."""
    rows = esn_grid_search(base, grid, log)
    if out is not None:
        from esl_mjx.run.atomic_write import write_text

        write_text(out, json.dumps({"shape": base.shape, "seed": base.seed, "grid": grid, "scores": rows}, indent=1))
    return rows
