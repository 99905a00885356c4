"""The paper's training windows and an invertible per-dataset normalisation.

Appendix B: each demonstration ``p`` (T, 2) is cut into ``N = T // R`` non-overlapping
windows ``P_i = p[i*R : i*R + R]``; the first point of each window is the model input and
the next ``R - 1`` points are its targets. With the paper's ``R = 49`` and LASA's
``T = 1000`` that is 20 windows (the last 20 points are never a target), each predicting
an action chunk of 48 points.

>>> import numpy as np
>>> pos = np.arange(7 * 100 * 2, dtype=np.float32).reshape(7, 100, 2)
>>> w = make_windows(pos, 49)
>>> w.inputs.shape, w.targets.shape
((7, 2, 2), (7, 2, 48, 2))
>>> bool((w.inputs[:, 1] == pos[:, 49]).all()), bool((w.targets[:, 1, -1] == pos[:, 97]).all())
(True, True)

The normalisation is one affine map per dataset that keeps the aspect ratio: the centre
of the bounding box goes to 0 and the larger half-extent to 1, so all points lie in
[-1, 1]. ``normalise`` and ``denormalise`` are pure and jit-able, and inverse to each other.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.errors import InvalidCurveError

__all__ = [
    "WINDOW",
    "CHUNK",
    "Windows",
    "Normaliser",
    "make_windows",
    "fit_normaliser",
    "normalise",
    "denormalise",
    "noisy_copies",
]

WINDOW: int = 49  # R in the paper: 1 input point + 48 targets.
CHUNK: int = WINDOW - 1  # action chunk length predicted per step.


class Windows(NamedTuple):
    """Inputs and targets of every window of every demonstration."""

    inputs: jax.Array  # (D, N, 2): P_{j,i}^0
    targets: jax.Array  # (D, N, R-1, 2): P_{j,i}^{1:R}


class Normaliser(NamedTuple):
    """The affine map ``x -> (x - centre) / scale`` (a pytree: pass it as an argument)."""

    centre: jax.Array  # (d,)
    scale: jax.Array  # ()


def _check_demos(pos, window: int) -> None:
    if not isinstance(window, (int, np.integer)) or window < 2:
        raise InvalidCurveError(f"window length must be an integer >= 2, got {window!r}")
    if pos.ndim != 3 or pos.shape[-1] < 1:
        raise InvalidCurveError(f"demos must have shape (D, T, d), got {tuple(pos.shape)}")
    if pos.shape[1] < window:
        raise InvalidCurveError(f"demos of {pos.shape[1]} points are shorter than one window ({window})")
    if not isinstance(pos, jax.core.Tracer) and not np.isfinite(np.asarray(pos)).all():
        raise InvalidCurveError("demos contain NaN or infinite values")


def make_windows(pos: jax.Array, window: int = WINDOW, *, stride: int | None = None,
                 n_windows: int | None = None) -> Windows:
    """Cuts demos (D, T, d) into ``T // window`` windows each (paper, App. B).

    ``stride`` (default ``window``, the paper's non-overlapping windows) is the offset between
    window starts: ``stride = window - 1`` makes each window's last target the next window's
    input, which is exactly what the closed loop feeds back. ``n_windows`` asks for that many
    windows, padding the demos at the end with their final point (the goal, held) when they
    are too short; default: as many as fit. Pure and jit-able (ints static); shapes and
    finiteness are checked on concrete input.

    >>> import numpy as np
    >>> w = make_windows(np.arange(10.0).reshape(1, 10, 1), 4, stride=3, n_windows=4)
    >>> w.inputs[0, :, 0].tolist(), w.targets[0, -1, :, 0].tolist()
    ([0.0, 3.0, 6.0, 9.0], [9.0, 9.0, 9.0])
    """
    _check_demos(pos, window)
    stride = window if stride is None else stride
    if not isinstance(stride, (int, np.integer)) or not 1 <= stride <= window:
        raise InvalidCurveError(f"window stride must be an integer in [1, {window}], got {stride!r}")
    d, t, dim = pos.shape
    pos = jnp.asarray(pos)
    if stride == window and n_windows is None:
        n = t // window
        blocks = pos[:, : n * window].reshape(d, n, window, dim)  # (D, N, R, d)
        return Windows(inputs=blocks[:, :, 0], targets=blocks[:, :, 1:])
    n = (t - window) // stride + 1 if n_windows is None else n_windows
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidCurveError(f"n_windows must be an integer >= 1, got {n!r}")
    need = (n - 1) * stride + window
    if need > t:  # hold the final point
        pos = jnp.concatenate([pos, jnp.repeat(pos[:, -1:], need - t, axis=1)], axis=1)
    rows = (np.arange(n) * stride)[:, None] + np.arange(window)[None, :]  # (N, R)
    blocks = pos[:, rows]  # (D, N, R, d)
    return Windows(inputs=blocks[:, :, 0], targets=blocks[:, :, 1:])


def fit_normaliser(pos: jax.Array) -> Normaliser:
    """The aspect-preserving map of all points in ``pos`` (..., d) onto [-1, 1]."""
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim < 2 or pos.size == 0:
        raise InvalidCurveError(f"need points of shape (..., d), got {pos.shape}")
    if not np.isfinite(pos).all():
        raise InvalidCurveError("points contain NaN or infinite values")
    flat = pos.reshape(-1, pos.shape[-1])
    lo, hi = flat.min(0), flat.max(0)
    scale = float(np.max(hi - lo) / 2)
    if not scale > 0:
        raise InvalidCurveError(f"all points coincide at {lo.tolist()}: cannot normalise")
    return Normaliser(jnp.asarray((lo + hi) / 2, jnp.float32), jnp.asarray(scale, jnp.float32))


def normalise(x: jax.Array, norm: Normaliser) -> jax.Array:
    """Dataset units -> model units; ``x`` (..., d)."""
    return (x - norm.centre) / norm.scale


def denormalise(y: jax.Array, norm: Normaliser) -> jax.Array:
    """Model units -> dataset units; inverse of :func:`normalise`."""
    return y * norm.scale + norm.centre


def noisy_copies(inputs: jax.Array, targets: jax.Array, noise: float, noise_from: int, copies: int,
                 seed: int, stream: int = 0) -> tuple[jax.Array, jax.Array]:
    """What every ridge fit with input noise sees: the windows (..., W, d) and ``copies`` copies whose
    inputs carry Gaussian noise of std ``noise`` on every window from ``noise_from``, stacked on axis 0;
    the targets repeated to match. ``noise <= 0`` or ``copies <= 0``: the windows alone. ``stream`` > 0
    draws the noise from a stream of ``seed`` of its own (a second set of copies beside the first).

    >>> x, y = noisy_copies(jnp.zeros((2, 3, 2)), jnp.ones((2, 3, 4, 2)), 0.1, 1, 2, seed=0)
    >>> x.shape, y.shape, bool((x[:2] == 0).all() and (x[:, 0] == 0).all() and (x[2:, 1:] != 0).all())
    ((6, 3, 2), (6, 3, 4, 2), True)
    """
    if noise <= 0 or copies <= 0:
        return inputs, targets
    mask = (jnp.arange(inputs.shape[-2]) >= noise_from)[:, None]
    key = jax.random.key(seed)
    keys = jax.random.split(jax.random.fold_in(key, stream) if stream else key, copies)
    noisy = [inputs + mask * noise * jax.random.normal(k, inputs.shape, inputs.dtype) for k in keys]
    return jnp.concatenate([inputs, *noisy]), jnp.concatenate([targets] * (copies + 1))
