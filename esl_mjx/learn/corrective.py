"""Corrective training data: copies of the demos pushed off their path that decay back to it.

A closed-loop drawing that is pushed by ``δ`` after query ``q`` is fed ``p + δ`` at query ``q + 1``
(:mod:`esl_mjx.learn.push`). A readout fitted on the demos alone never saw such an input, and a
strongly regularised one keeps the displacement (ρ ≈ 1, an open-loop template). Corrective copies
show it what to do: for a demo ``d`` (T points, held at its last point to the windows' length),
a push of ``δ`` at window ``i₀`` (point ``t₀ = i₀ s``, ``s`` the window stride) makes the path

    p(t) = d(t)                       t < t₀,
    p(t) = d(t) + δ β^(t − t₀)        t ≥ t₀,        β = 2^(−1/h),

so window ``i₀``'s input is the displaced position ``d(t₀) + δ`` and every target chunk from there
on lies on the same path, decaying back to the demo with half-life ``h`` points. The windows are
cut as the demos' (:func:`esl_mjx.data.windows.make_windows`), and only windows ``i ≥ i₀`` of a copy
are new data (the earlier ones are the demo's own): :func:`corrective_windows` returns that mask.
Everything stays linear in the readout, so a ridge regression fits it.

The copies' pushes (:func:`push_plan`) are deterministic: copy ``k`` at window
``i₀ = 1 + (k mod n_push)`` in direction ``φ_k = 2π frac(k g)``, ``g = (√5 − 1)/2`` (golden-angle
directions, spread evenly for any number of copies), all of one radius.

>>> import numpy as np
>>> windows, offsets = push_plan(3, 2, 1.0)
>>> windows.tolist(), np.round(offsets, 3).tolist()
([1, 2, 1], [[1.0, 0.0], [-0.737, -0.675], [0.087, 0.996]])
>>> d = np.zeros((1, 7, 1))
>>> w, mask = corrective_windows(d, np.array([1]), np.array([[8.0]]), half_life=1.0, window=3, stride=2)
>>> w.inputs[0, :, 0].tolist(), w.targets[0, 1, :, 0].tolist(), mask.tolist()
([0.0, 8.0, 2.0], [4.0, 2.0], [[False, True, True]])
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from esl_mjx.data.windows import CHUNK, WINDOW, Windows, make_windows
from esl_mjx.errors import InvalidConfigError

__all__ = ["GOLDEN", "push_plan", "hold_to", "decaying_push", "corrective_paths", "corrective_windows"]

GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def push_plan(copies: int, n_push: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """``(windows (K,) int, offsets (K, 2))`` of ``copies`` pushes (module docstring): windows
    ``1 .. n_push`` in turn, golden-angle directions, length ``radius``."""
    if not (isinstance(copies, (int, np.integer)) and copies >= 1):
        raise InvalidConfigError(f"corrective copies={copies!r}: must be an integer >= 1")
    if not (isinstance(n_push, (int, np.integer)) and n_push >= 1):
        raise InvalidConfigError(f"corrective push windows={n_push!r}: must be an integer >= 1")
    if not (np.isfinite(radius) and radius > 0):
        raise InvalidConfigError(f"corrective push radius={radius!r}: must be a positive number")
    k = np.arange(copies)
    phi = 2 * np.pi * np.mod(k * GOLDEN, 1.0)
    return 1 + k % n_push, radius * np.stack([np.cos(phi), np.sin(phi)], axis=-1)


def hold_to(pos, n_points: int):
    """Demos ``pos`` (D, T, d) held at their last point to ``n_points`` (cut there when longer)."""
    xp = np if isinstance(pos, np.ndarray) else jnp
    t = pos.shape[1]
    if n_points <= t:
        return pos[:, :n_points]
    return xp.concatenate([pos, xp.repeat(pos[:, -1:], n_points - t, axis=1)], axis=1)


def decaying_push(path, t0: int, delta, half_life: float):
    """``path`` (..., T, d) plus ``δ β^(t − t₀)`` from point ``t0`` on, ``β = 2^(−1/half_life)``.

    >>> decaying_push(np.zeros((5, 1)), 2, np.array([4.0]), 1.0)[:, 0].tolist()
    [0.0, 0.0, 4.0, 2.0, 1.0]
    """
    if not half_life > 0:
        raise InvalidConfigError(f"corrective half-life={half_life!r}: must be > 0 points")
    xp = np if isinstance(path, np.ndarray) else jnp
    t = xp.arange(path.shape[-2], dtype=path.dtype) - t0
    decay = xp.where(t >= 0, 0.5 ** (xp.maximum(t, 0) / half_life), 0.0).astype(path.dtype)
    return path + decay[:, None] * xp.asarray(delta, path.dtype)[..., None, :]


def corrective_paths(demos, windows, offsets, half_life: float, n_points: int, stride: int = CHUNK):
    """The pushed paths ``(D·K, n_points, d)`` of demos ``(D, T, d)`` (demo-major: copy ``k`` of demo
    ``i`` at ``i·K + k``) and the window each is pushed at ``(D·K,)``: copy ``k`` is pushed by
    ``offsets[k]`` at point ``windows[k] · stride``."""
    demos = np.asarray(demos)
    windows, offsets = np.asarray(windows, int), np.asarray(offsets, demos.dtype)
    if windows.ndim != 1 or offsets.shape != (windows.shape[0], demos.shape[-1]):
        raise InvalidConfigError(f"corrective pushes: windows {windows.shape} and offsets {offsets.shape} "
                                 f"must be (K,) and (K, {demos.shape[-1]})")
    if windows.size and (windows.min() < 0 or windows.max() * stride >= n_points):
        raise InvalidConfigError(f"corrective push windows {windows.min()}..{windows.max()}: must start inside "
                                 f"the {n_points}-point path (stride {stride})")
    held = hold_to(demos, n_points)
    paths = [decaying_push(held[i], int(w) * stride, o, half_life)
             for i in range(held.shape[0]) for w, o in zip(windows, offsets)]
    return np.stack(paths), np.tile(windows, held.shape[0])


def corrective_windows(demos, windows, offsets, half_life: float, n_windows: int | None = None,
                       window: int = WINDOW, stride: int = CHUNK) -> tuple[Windows, np.ndarray]:
    """The windows of :func:`corrective_paths` (cut like the demos': ``stride``, ``n_windows``; default
    as many as the demos give) and the mask ``(D·K, W)`` of the windows that are new data, ``i ≥ i₀``."""
    demos = np.asarray(demos)
    n = n_windows or (demos.shape[1] - window) // stride + 1
    paths, first = corrective_paths(demos, windows, offsets, half_life, (n - 1) * stride + window, stride)
    w = make_windows(paths, window, stride=stride, n_windows=n)
    return w, np.arange(n)[None, :] >= first[:, None]
