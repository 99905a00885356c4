"""Which demos a run trains on and which it is scored on: the paper's protocol and leave-one-out.

``"train"`` (the paper's): train on all 7 demos of a shape and score the same 7.
``"heldout"``: leave one demo out — fold ``k`` trains on the other 6 and scores demo ``k``,
drawn from its own start point, which the model never saw; a run without a fold runs all 7
folds and reports their mean. Every choice a run makes from data (the normaliser, a warm
start's ridge penalty) sees only its training demos.

>>> split("train", None)
((0, 1, 2, 3, 4, 5, 6), (0, 1, 2, 3, 4, 5, 6))
>>> split("heldout", 3)
((0, 1, 2, 4, 5, 6), (3,))
>>> start_offsets((2.0,), 4).round(6).tolist()
[[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0], [-0.0, -2.0]]
"""

from __future__ import annotations

import numpy as np

from esl_mjx.errors import InvalidConfigError

__all__ = ["PROTOCOLS", "N_DEMOS", "check_protocol", "split", "start_offsets"]

PROTOCOLS: tuple[str, ...] = ("train", "heldout")
N_DEMOS = 7  # demos per LASA shape


def check_protocol(protocol: str, fold: int | None, n_demos: int = N_DEMOS) -> None:
    """Refuses an unknown protocol, a fold out of range and a fold with the train protocol."""
    if protocol not in PROTOCOLS:
        raise InvalidConfigError(f"protocol={protocol!r}: unknown; valid: {', '.join(PROTOCOLS)}")
    if fold is None:
        return
    if protocol == "train":
        raise InvalidConfigError(f"fold={fold!r}: a fold needs protocol 'heldout' (the train protocol scores "
                                 f"every training demo)")
    if not isinstance(fold, int) or isinstance(fold, bool) or not 0 <= fold < n_demos:
        raise InvalidConfigError(f"fold={fold!r}: must be an integer in [0, {n_demos})")


def split(protocol: str, fold: int | None, n_demos: int = N_DEMOS) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(training demos, scored demos)`` of one run; ``fold`` is required by ``"heldout"``."""
    check_protocol(protocol, fold, n_demos)
    every = tuple(range(n_demos))
    if protocol == "train":
        return every, every
    if fold is None:
        raise InvalidConfigError("protocol 'heldout' with fold=None runs every fold: split one fold at a time")
    return tuple(i for i in every if i != fold), (fold,)


def start_offsets(radii: tuple[float, ...], n_angles: int) -> np.ndarray:
    """Displacements of a start point, ``n_angles`` evenly spaced on each circle of radius ``r``:
    ``r (cos 2πj/n, sin 2πj/n)``, j = 0..n-1, radius-major; (len(radii) * n_angles, 2)."""
    a = 2 * np.pi * np.arange(n_angles) / n_angles
    unit = np.stack([np.cos(a), np.sin(a)], axis=-1)
    return np.concatenate([r * unit for r in radii]).astype(np.float32)
