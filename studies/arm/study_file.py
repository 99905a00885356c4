"""``study.json``: the study's data, one record per (label, seed, sigma), validated on every read and write.

Layout (:func:`new_study`)::

    {"schema": "esl_mjx.sim_study/1", "shape": "Sshape", "fold": 0,    # the held-out demo scored
     "sigmas": [0.0, ...], "repeats": 8, "points": 1000, "arms": 8,    # arms = held-out demos x repeats
     "runs": [{"label", "seed", "run"[, "from"]}, ...],                # where each policy came from (and
                                                                       # the run an end-to-end fine-tune started from)
     "controls": [{"seed", "input_noise", "rms_induced", ..., "steps"}, ...],   # noise_control's matching
     "records": [{"label", "seed", "sigma", "frechet", "on_board", "jerk"}, ...]}

Every record holds ``arms`` entries, arm ``i`` the same arm (start, noise key ``i`` of the seed and
sigma) under every label: a record of another length is refused, since its arms could not pair.
Written atomically (:mod:`esl_mjx.run.atomic_write`), after validation.

>>> s = new_study("Sshape", 0, [0.0], 1, 49, 2, [dict(label="ff", seed=0, sigma=0.0, frechet=[1.0, None],
...               on_board=[True, False], jerk=[3.0, None])])
>>> validate(s)["arms"], arm_scores(s, "ff", 0.0)[0]
(2, [0])
"""

from __future__ import annotations

import math
import os

import numpy as np

from esl_mjx.errors import InvalidConfigError, RunFileError
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.run_dir import read_json
from studies.arm.bootstrap import ArmScores
from studies.arm.records import LABELS, RECORD_KEYS

__all__ = ["SCHEMA", "new_study", "validate", "read_study", "write_study", "merge_studies", "arm_scores",
           "paired_scores"]

SCHEMA = "esl_mjx.sim_study/1"
_HEADER = ("shape", "fold", "sigmas", "repeats", "points", "arms")  # what two mergeable studies share


def new_study(shape: str, fold: int, sigmas, repeats: int, points: int, arms: int, records: list,
              runs: list | None = None, controls: list | None = None) -> dict:
    """A study dict (validated on write)."""
    return dict(schema=SCHEMA, shape=shape, fold=int(fold), sigmas=[float(s) for s in sigmas], repeats=int(repeats),
                points=int(points), arms=int(arms), runs=list(runs or []), controls=list(controls or []),
                records=list(records))


def _int(v, least: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= least


def _score(v) -> bool:
    """A finite number >= 0 (a Fréchet distance or a jerk)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0


def _check_record(r, i: int, study: dict, where: str) -> tuple:
    if not isinstance(r, dict) or set(r) != set(RECORD_KEYS):
        got = sorted(r) if isinstance(r, dict) else type(r).__name__
        raise InvalidConfigError(f"{where}: record {i} must have exactly the keys {list(RECORD_KEYS)}, got {got}")
    name = f"{where}: record {i} ({r['label']!r}, seed {r['seed']!r}, sigma {r['sigma']!r})"
    if r["label"] not in LABELS:
        raise InvalidConfigError(f"{name}: label must be one of {', '.join(LABELS)}")
    if not _int(r["seed"], 0) or r["sigma"] not in study["sigmas"]:
        raise InvalidConfigError(f"{name}: seed must be an integer >= 0 and sigma one of {study['sigmas']}")
    for k in ("frechet", "on_board", "jerk"):
        if not isinstance(r[k], list) or len(r[k]) != study["arms"]:
            n = len(r[k]) if isinstance(r[k], list) else type(r[k]).__name__
            raise InvalidConfigError(f"{name}: {k} has {n} arms, not the study's {study['arms']}: its arms would not "
                                     "pair with the other labels' (arm i is the same arm under every label)")
    for a, (f, on, j) in enumerate(zip(r["frechet"], r["on_board"], r["jerk"])):
        diverged = f is None
        if not isinstance(on, bool) or not (diverged or _score(f)) or not ((j is None) == diverged or _score(j)) \
                or (diverged and (on or j is not None)):
            raise InvalidConfigError(f"{name}: arm {a} has frechet {f!r}, on_board {on!r}, jerk {j!r} (scores >= 0, "
                                     "or a diverged arm: frechet and jerk null, not on board)")
    return r["label"], r["seed"], r["sigma"]


def validate(study, where: str = "study") -> dict:
    """``study`` if it follows the layout of the module docstring, else :class:`InvalidConfigError` naming the fault."""
    if not isinstance(study, dict) or study.get("schema") != SCHEMA:
        got = study.get("schema") if isinstance(study, dict) else type(study).__name__
        raise InvalidConfigError(f"{where}: not a study file (schema {got!r}, expected {SCHEMA!r})")
    missing = [k for k in (*_HEADER, "runs", "controls", "records") if k not in study]
    if missing:
        raise InvalidConfigError(f"{where}: missing keys {missing}")
    sig = study["sigmas"]
    if not isinstance(sig, list) or not sig or not all(_score(s) for s in sig) or len(set(sig)) != len(sig):
        raise InvalidConfigError(f"{where}: sigmas {sig!r} must be distinct finite numbers >= 0")
    if not isinstance(study["shape"], str) or not _int(study["fold"], 0):
        raise InvalidConfigError(f"{where}: shape must be a name and fold an integer >= 0")
    if not all(_int(study[k], 1) for k in ("repeats", "arms")) or not _int(study["points"], 2):
        raise InvalidConfigError(f"{where}: repeats and arms must be integers >= 1, points >= 2")
    if not all(isinstance(study[k], list) for k in ("runs", "controls", "records")):
        raise InvalidConfigError(f"{where}: runs, controls and records must be lists")
    seen = set()
    for i, r in enumerate(study["records"]):
        key = _check_record(r, i, study, where)
        if key in seen:
            raise InvalidConfigError(f"{where}: record {i} repeats (label, seed, sigma) = {key}")
        seen.add(key)
    return study


def read_study(path: str | os.PathLike) -> dict:
    """The validated study in ``path`` (a missing, cut or malformed file: a typed error naming it)."""
    try:
        d = read_json(path)
    except RunFileError as e:
        raise InvalidConfigError(f"cannot read study {str(path)!r}: {e}") from None
    return validate(d, str(path))


def write_study(path: str | os.PathLike, study: dict) -> None:
    """Validates ``study``, then writes it to ``path`` atomically (nothing is written if it is refused)."""
    write_json(path, validate(study, str(path)))


def merge_studies(studies: list[dict]) -> dict:
    """One study of several with the same header (shape, fold, sigmas, repeats, points, arms): their
    records, runs and controls together; a (label, seed, sigma) in two of them is refused."""
    if not studies:
        raise InvalidConfigError("nothing to merge")
    head = {k: studies[0][k] for k in _HEADER}
    for s in studies[1:]:
        other = {k: s[k] for k in _HEADER}
        if other != head:
            diff = {k: (head[k], other[k]) for k in _HEADER if head[k] != other[k]}
            raise InvalidConfigError(f"studies of different setups cannot be merged: {diff}")
    merged = new_study(**head, records=[r for s in studies for r in s["records"]],
                       runs=[r for s in studies for r in s["runs"]], controls=[c for s in studies for c in s["controls"]])
    return validate(merged, "merged study")


def arm_scores(study: dict, label: str, sigma: float) -> tuple[list[int], ArmScores]:
    """``(seeds, ArmScores)`` of ``label`` at ``sigma``: one row per seed, in seed order (none: empty)."""
    rows = sorted((r for r in study["records"] if r["label"] == label and r["sigma"] == sigma), key=lambda r: r["seed"])

    def arr(k, fill):
        return np.array([[fill if v is None else v for v in r[k]] for r in rows], dtype=float).reshape(
            len(rows), study["arms"])

    return [r["seed"] for r in rows], ArmScores(arr("frechet", np.nan), arr("on_board", 0.0).astype(bool),
                                                  arr("jerk", np.nan))


def paired_scores(study: dict, base: str, other: str, sigma: float) -> tuple[list[int], ArmScores, ArmScores]:
    """The seeds scored under both labels at ``sigma`` and both labels' :class:`ArmScores` on them."""
    sb, b = arm_scores(study, base, sigma)
    so, o = arm_scores(study, other, sigma)
    seeds = sorted(set(sb) & set(so))
    ib, io = [sb.index(s) for s in seeds], [so.index(s) for s in seeds]
    return seeds, ArmScores(*(a[ib] for a in b)), ArmScores(*(a[io] for a in o))
