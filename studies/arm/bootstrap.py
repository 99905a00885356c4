"""The seed-level (hierarchical) bootstrap of the paired differences of two labels on the same arms.

Data of one comparison at one noise level: seeds ``s = 1..S``, each with the same ``n`` arms scored
under both labels (arm ``a`` of seed ``s`` met the same noise keys under each): Fréchet ``F``,
on-board flag ``O`` (a diverged arm is off board, its ``F`` and jerk ``J`` are NaN), for the base
label ``b`` and the other ``o``. The three statistics of a pool ``P`` of (seed, arm) pairs::

    frechet_on_board = mean_{(s,a) in P, O_b[s,a] and O_o[s,a]} (F_o[s,a] - F_b[s,a])   # paired, on board under both
    off_board_rate   = mean_{P} (1 - O_o) - mean_{P} (1 - O_b)
    median_jerk      = median_{P, J_o finite} J_o - median_{P, J_b finite} J_b

The estimate is the statistic of the data (``P`` = every arm of every seed). One bootstrap draw
resamples the seeds with replacement (``s*_1..s*_S``), then, within each drawn seed, its ``n``
arms with replacement (``a*_{k,1..n}``): ``P* = {(s*_k, a*_{k,j})}``, ``S n`` pairs (a seed drawn
twice enters twice, with two arm draws). The CI is the percentile interval of the statistic over
the draws (draws where it is undefined, e.g. no arm on board under both, are dropped and counted).
Resampling seeds carries the spread between trained policies (seeds) into the CI; resampling arms
within them the spread of the noise draws. The draws come from :func:`resample_indices`, so a
reference loop over the same draws recomputes every value (tests/test_sim_study.py).

>>> f = np.array([[1.0, 2.0], [3.0, 4.0]])
>>> on = np.ones((2, 2), bool)
>>> r = seed_bootstrap(ArmScores(f, on, f), ArmScores(f + 0.5, on, f), resamples=200)
>>> r["frechet_on_board"]["diff"], r["frechet_on_board"]["ci"], r["off_board_rate"]["diff"]
(0.5, (0.5, 0.5), 0.0)
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from esl_mjx.errors import InvalidConfigError

__all__ = ["STATS", "ArmScores", "resample_indices", "statistics", "seed_bootstrap"]

STATS = ("frechet_on_board", "off_board_rate", "median_jerk")
_CHUNK = 1000  # resamples per vectorised block (bounded memory)


class ArmScores(NamedTuple):
    """One label's per-arm scores at one noise level, seeds x arms."""

    frechet: np.ndarray  # (S, n) float, NaN where the arm diverged
    on_board: np.ndarray  # (S, n) bool: drew without leaving the board or diverging
    jerk: np.ndarray  # (S, n) float, NaN where the arm diverged


def _check(base: ArmScores, other: ArmScores) -> tuple[int, int]:
    shapes = {np.shape(a) for a in (*base, *other)}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2 or 0 in next(iter(shapes)):
        raise InvalidConfigError(f"paired scores need (seeds, arms) arrays of one non-empty shape, got {sorted(shapes)}")
    return next(iter(shapes))


def resample_indices(n_seeds: int, n_arms: int, resamples: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The bootstrap draws: ``seed_idx`` (B, S), then ``arm_idx`` (B, S, n), both from one ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    seed_idx = rng.integers(0, n_seeds, size=(resamples, n_seeds))
    arm_idx = rng.integers(0, n_arms, size=(resamples, n_seeds, n_arms))
    return seed_idx, arm_idx


def statistics(base: ArmScores, other: ArmScores, seed_idx: np.ndarray, arm_idx: np.ndarray) -> dict[str, np.ndarray]:
    """The three statistics (see the module docstring) of each pool: ``{stat: (B,)}``, NaN where undefined."""
    def pool(a):  # (S, n) -> (B, S n): the arms of each draw, seed by seed
        return np.asarray(a)[seed_idx[:, :, None], arm_idx].reshape(len(seed_idx), -1)

    fb, fo, ob, oo, jb, jo = (pool(a) for a in (base.frechet, other.frechet, base.on_board.astype(bool),
                                                 other.on_board.astype(bool), base.jerk, other.jerk))
    both = ob & oo
    count = both.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        frechet = np.where(both, fo - fb, 0.0).sum(axis=1) / count  # 0/0 -> NaN: no arm on board under both
    off = (~oo).mean(axis=1) - (~ob).mean(axis=1)
    with warnings.catch_warnings():  # an all-diverged pool: NaN, no warning
        warnings.simplefilter("ignore", RuntimeWarning)
        jerk = np.nanmedian(jo, axis=1) - np.nanmedian(jb, axis=1)
    return dict(frechet_on_board=frechet, off_board_rate=off, median_jerk=jerk)


def seed_bootstrap(base: ArmScores, other: ArmScores, resamples: int = 10000, seed: int = 0,
                   level: float = 0.95) -> dict:
    """``{stat: {"diff", "ci", "defined"}, "seeds", "arms", "resamples"}`` of ``other - base``.

    ``diff``: the statistic of the data; ``ci``: the percentile interval at ``level`` over the draws
    where it is defined (``None`` if none is); ``defined``: how many draws those were.
    """
    n_seeds, n_arms = _check(base, other)
    if not isinstance(resamples, int) or resamples < 1:
        raise InvalidConfigError(f"resamples must be a positive integer, got {resamples!r}")
    if not 0 < level < 1:
        raise InvalidConfigError(f"level must be in (0, 1), got {level!r}")
    point = statistics(base, other, np.arange(n_seeds)[None], np.tile(np.arange(n_arms), (1, n_seeds, 1)))
    seed_idx, arm_idx = resample_indices(n_seeds, n_arms, resamples, seed)
    draws = {k: np.empty(resamples) for k in STATS}
    for start in range(0, resamples, _CHUNK):
        block = statistics(base, other, seed_idx[start:start + _CHUNK], arm_idx[start:start + _CHUNK])
        for k in STATS:
            draws[k][start:start + _CHUNK] = block[k]
    out = dict(seeds=n_seeds, arms=n_arms, resamples=resamples, level=level)
    for k in STATS:
        ok = draws[k][np.isfinite(draws[k])]
        lo, hi = np.percentile(ok, [50 * (1 - level), 50 * (1 + level)]) if len(ok) else (None, None)
        diff = float(point[k][0])
        out[k] = dict(diff=diff if np.isfinite(diff) else None, defined=int(len(ok)),
                      ci=(float(lo), float(hi)) if len(ok) else None)
    return out
