"""Trained run directories -> the study's records: every policy on the held-out demo, the same arms for all.

Every run must hold one held-out fold (``protocol="heldout"``, the same ``fold`` and shape for all):
it trained, and an end-to-end run selected, on the other six demos; here it draws the held-out demo
``repeats`` times per sigma. Arm ``i`` of seed ``s`` at sigma index ``k`` has the noise key
``split(fold_in(key(s), k), repeats)[i]`` (:func:`esl_mjx.sim.evaluation.evaluate_policy` with
``seed=s``) under every label, so the labels of one seed pair arm for arm; seeds differ in their
policies and in their noise draws. The runs of one architecture are drawn together, one compiled
program for all seeds (:func:`esl_mjx.sim.evaluation.evaluate_policies`). Runs may be evaluated in
several calls (same sigmas, repeats, points) and merged (:func:`studies.arm.study_file.merge_studies`).
"""

from __future__ import annotations

import os

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.run_dir import read_json
from studies.arm.records import NOISE_MATCH, run_records, study_label
from studies.arm.study_file import new_study, validate

__all__ = ["check_sigmas", "check_points", "check_runs", "evaluate_study"]


def check_sigmas(sigmas) -> list[float]:
    """``sigmas`` as floats if they are distinct, finite and >= 0 (the study's noise levels).

    >>> check_sigmas([0, 0.01, 0.01])
    Traceback (most recent call last):
    ...
    esl_mjx.errors.InvalidConfigError: sigma 0.01 is listed twice in [0, 0.01, 0.01]
    """
    out = []
    for s in sigmas:
        if not (isinstance(s, (int, float)) and s >= 0 and s < float("inf")):
            raise InvalidConfigError(f"sigma {s!r} must be a finite number >= 0")
        if float(s) in out:
            raise InvalidConfigError(f"sigma {s!r} is listed twice in {list(sigmas)}")
        out.append(float(s))
    if not out:
        raise InvalidConfigError("the sigma list is empty")
    return out


def check_points(points: int, length: int, shape: str, flag: str = "--points") -> None:
    """Refuses a drawing (or segment) of ``points`` pen points longer than the ``length``-point demos."""
    if not isinstance(points, int) or not 2 <= points <= length:
        raise InvalidConfigError(f"{flag} {points!r}: must be 2..{length}, the length of the demos of {shape!r}")


def check_runs(runs) -> tuple[str, int, list[tuple[str, str, object]]]:
    """``(shape, fold, [(run, label, RunConfig)])`` of run directories of one held-out fold, before any compute."""
    from esl_mjx.data.lasa import resolve_name
    from esl_mjx.learn.run_dir import read_policy_config

    items, seen, setup = [], {}, None
    for run in runs:
        cfg, label = read_policy_config(run), study_label(run)
        if cfg.protocol != "heldout" or cfg.fold is None:
            raise InvalidConfigError(f"run {str(run)!r} was not trained with one demo held out "
                                     f"(protocol {cfg.protocol!r}, fold {cfg.fold!r})")
        this = (resolve_name(cfg.shape), cfg.fold)
        if setup is not None and this != setup:
            raise InvalidConfigError(f"run {str(run)!r} holds out {this}, the others {setup} (shape, fold)")
        setup = this
        if (label, cfg.seed) in seen:
            raise InvalidConfigError(f"runs {seen[label, cfg.seed]!r} and {str(run)!r} are both {label!r} seed {cfg.seed}")
        seen[label, cfg.seed] = str(run)
        items.append((str(run), label, cfg))
    if setup is None:
        raise InvalidConfigError("no run directories given")
    return setup[0], setup[1], items


def _control(run: str, seed: int) -> dict:
    return dict(read_json(os.path.join(run, NOISE_MATCH)), seed=seed)


def evaluate_study(runs, sigmas, repeats: int, points: int, programs) -> dict:
    """The study (:mod:`~studies.arm.study_file`) of ``runs`` on their held-out demo."""
    from esl_mjx.data import lasa
    from esl_mjx.learn.run_dir import load_policy
    from esl_mjx.sim.evaluation import evaluate_policies
    from esl_mjx.sim.run_dir import sim_fields

    sigmas = check_sigmas(sigmas)
    if not isinstance(repeats, int) or repeats < 1:
        raise InvalidConfigError(f"repeats must be an integer >= 1, got {repeats!r}")
    shape, fold, items = check_runs(runs)
    data = lasa.load(shape)
    check_points(points, data.pos.shape[1], shape)
    demos = data.pos[[fold]]
    records, provenance, controls = [], [], []
    loaded = [load_policy(run)[:2] for run, _, _ in items]
    every = evaluate_policies([(p, params, cfg, cfg.seed) for (p, params), (_, _, cfg) in zip(loaded, items)],
                              programs, demos, data.dt, sigmas, repeats, points, per_arm=True)
    for (run, label, cfg), scores in zip(items, every):
        records += run_records(label, cfg.seed, scores)
        provenance.append(dict(label=label, seed=cfg.seed, run=run,  # and what a fine-tune started from
                               **({"from": sim_fields(run).get("init_run")} if label == "end_to_end" else {})))
        if label == "noise_control":
            controls.append(_control(run, cfg.seed))
    return validate(new_study(shape, fold, sigmas, repeats, points, len(demos) * repeats, records, provenance, controls))
