"""The study's labels and its records: one per (label, seed, sigma), the per-arm scores of one policy.

A record is ``{"label", "seed", "sigma", "frechet": [per arm], "on_board": [per arm], "jerk": [per
arm]}``; arm ``i`` is the same arm (start, noise key) for every label at that (seed, sigma), so
``other["frechet"][i] - base["frechet"][i]`` is a paired difference. A diverged arm has Fréchet and
jerk ``None`` and is not on board. Labels come from run directories (:func:`study_label`).

>>> level = {"per_arm": {"frechet": [1.5, None], "on_board": [True, False], "jerk": [2.0, None]}}
>>> level_record("ff", 3, 0.01, level)
{'label': 'ff', 'seed': 3, 'sigma': 0.01, 'frechet': [1.5, None], 'on_board': [True, False], 'jerk': [2.0, None]}
"""

from __future__ import annotations

import os
import pathlib

from esl_mjx.errors import InvalidConfigError

__all__ = ["LABELS", "RECORD_KEYS", "NOISE_MATCH", "study_label", "level_record", "run_records"]

LABELS = ("kinematic", "end_to_end", "noise_control", "ff", "ff_ens", "ff_end_to_end")
RECORD_KEYS = ("label", "seed", "sigma", "frechet", "on_board", "jerk")
NOISE_MATCH = "noise_match.json"  # in a noise_control run: the measured error and the input noise it gave


def study_label(run_dir: str | os.PathLike) -> str:
    """The study label of a run directory: its model, the ESL's mode, a control by its :data:`NOISE_MATCH`."""
    from esl_mjx.learn.run_dir import read_policy_config
    from esl_mjx.sim.run_dir import sim_fields

    cfg = read_policy_config(run_dir)
    mode = sim_fields(run_dir).get("mode", "kinematic")
    if cfg.model == "esl":
        if mode == "end_to_end":
            return "end_to_end"
        return "noise_control" if (pathlib.Path(run_dir) / NOISE_MATCH).is_file() else "kinematic"
    if cfg.model in ("ff", "ff_ens") and mode == "kinematic":
        return cfg.model
    if cfg.model == "ff" and mode == "end_to_end":
        return "ff_end_to_end"
    raise InvalidConfigError(f"run {str(run_dir)!r} ({cfg.model}, {mode}) is none of the study's labels "
                             f"({', '.join(LABELS)})")


def level_record(label: str, seed: int, sigma: float, level: dict) -> dict:
    """The record of one noise level of :func:`esl_mjx.sim.evaluation.evaluate_policy` (``per_arm=True``)."""
    if label not in LABELS:
        raise InvalidConfigError(f"label {label!r} is not one of {', '.join(LABELS)}")
    arms = level["per_arm"]
    return dict(label=label, seed=int(seed), sigma=float(sigma), frechet=list(arms["frechet"]),
                on_board=[bool(b) for b in arms["on_board"]], jerk=list(arms["jerk"]))


def run_records(label: str, seed: int, scores: dict) -> list[dict]:
    """The records of one policy: one per noise level of ``scores`` (``{sigma_key: level}``), in order."""
    return [level_record(label, seed, v["sigma"], v) for v in scores.values()]
