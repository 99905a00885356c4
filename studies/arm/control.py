"""The ``noise_control`` label from run folders: the kinematic and end-to-end runs it is matched to,
its measured feedback noise (kept in the run folder), and its training with the matched steps.

The arithmetic and the measurement are :mod:`studies.arm.noise_match`'s; this reads and checks the
runs they need and writes what they give: ``noise_match.json`` (:data:`studies.arm.records.NOISE_MATCH`)
when measured, again with the steps when trained, and the match in the control's ``metrics.json``.
A rerun keeps a measurement made for the same run and sigma and refuses one made for another.
"""

from __future__ import annotations

import os
import pathlib

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import RunConfig
from studies.arm.records import NOISE_MATCH, study_label

__all__ = ["kinematic_config", "end_to_end_steps", "measured_match", "measured_matches", "train_control"]


def kinematic_config(run: str | os.PathLike) -> RunConfig:
    """The policy config of ``run`` if it is a held-out kinematic ESL run (``--kinematic``)."""
    from esl_mjx.learn.run_dir import read_policy_config

    kin = read_policy_config(run)
    if study_label(run) != "kinematic" or kin.protocol != "heldout":
        raise InvalidConfigError(f"--kinematic {str(run)!r} is not a held-out kinematic ESL run")
    return kin


def end_to_end_steps(run: str | os.PathLike, kin_cfg: RunConfig) -> tuple[int, float]:
    """``(steps taken, training noise)`` of an end-to-end run that fine-tuned the kinematic run of ``kin_cfg``."""
    from esl_mjx.learn.run_dir import read_policy_config
    from esl_mjx.run.run_dir import METRICS, read_json
    from esl_mjx.sim.run_dir import sim_fields

    if study_label(run) != "end_to_end":
        raise InvalidConfigError(f"--end-to-end {str(run)!r} is not an end-to-end ESL run")
    if read_policy_config(run).to_dict() != kin_cfg.to_dict():
        raise InvalidConfigError(f"--end-to-end {str(run)!r} did not fine-tune --kinematic (another policy config)")
    steps = read_json(pathlib.Path(run) / METRICS).get("steps")
    if not isinstance(steps, int):
        raise InvalidConfigError(f"--end-to-end {str(run)!r}: its metrics.json has no step count (not finished?)")
    return steps, float(sim_fields(run)["noise"])


def measured_match(wd: pathlib.Path, kinematic: str, kin: RunConfig, sigma: float, train_pos, arms: int,
                   points: int, model_xml: str | None = None, programs=None) -> dict:
    """The match kept in ``wd`` (a rerun), checked against this call, or measured now on the arm and written
    (on ``programs``, a :class:`~esl_mjx.sim.programs.SimPrograms` whose compiled loops it shares, else its own
    on ``model_xml``'s writer)."""
    return measured_matches([wd], [kinematic], [kin], sigma, train_pos, arms, points, model_xml, programs)[0]


def measured_matches(wds, kinematics, kins, sigma: float, train_pos, arms: int, points: int,
                     model_xml: str | None = None, programs=None) -> list[dict]:
    """:func:`measured_match` of several seeds' control folders ``wds`` and kinematic runs: those not kept
    are measured together, in one stacked program (:func:`studies.arm.noise_match.measure_feedback_noises`)."""
    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.run.run_dir import read_json

    out, todo = [], []
    for i, (wd, kin) in enumerate(zip(wds, kins)):
        path = pathlib.Path(wd) / NOISE_MATCH
        if path.is_file():
            old = read_json(path)
            this = dict(sigma=sigma, seed=kin.seed, shape=kin.shape, fold=kin.fold)
            if any(old.get(k) != v for k, v in this.items()):
                raise InvalidConfigError(f"{str(path)!r} was measured for another run or sigma "
                                         f"({ {k: old.get(k) for k in this} }, not {this})")
            out.append(old)
        else:
            out.append(None)
            todo.append(i)
    if not todo:
        return out
    from esl_mjx.learn.run_dir import load_policy
    from esl_mjx.sim.programs import SimPrograms
    from esl_mjx.sim.writer import build_writer
    from studies.arm.noise_match import measure_feedback_noises

    loaded = [load_policy(kinematics[i], expect_model="esl") for i in todo]
    programs = programs if programs is not None else SimPrograms(build_writer(model_xml))
    matches = measure_feedback_noises([(p, params, cfg, kins[i].seed) for i, (p, params, cfg) in zip(todo, loaded)],
                                      programs, train_pos, sigma, arms, points)
    for i, match in zip(todo, matches):
        out[i] = dict(match, kinematic=kinematics[i], shape=kins[i].shape, fold=kins[i].fold)
        write_json(pathlib.Path(wds[i]) / NOISE_MATCH, out[i])
    return out


def train_control(wd: pathlib.Path, kin: RunConfig, match: dict, sim_steps: int, end_to_end: str,
                  progress: bool = True) -> RunConfig:
    """Trains the control in ``wd`` (:func:`studies.arm.noise_match.control_config`) and records the match."""
    from esl_mjx.learn.pipeline import train_and_evaluate
    from esl_mjx.run.atomic_write import write_json
    from esl_mjx.run.run_dir import METRICS, read_json
    from studies.arm.noise_match import control_config

    cfg = control_config(kin, match["input_noise"], sim_steps)
    match = dict(match, steps=cfg.optimiser.steps, sim_steps=sim_steps, kinematic_steps=kin.optimiser.steps, end_to_end=end_to_end)
    write_json(wd / NOISE_MATCH, match)
    train_and_evaluate(cfg, wd, progress=progress)
    write_json(wd / METRICS, dict(read_json(wd / METRICS), noise_match=match))
    return cfg
