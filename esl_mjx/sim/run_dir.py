"""The run directory of a sim run: its layout, the one workdir rule, and the runs written before it.

Layout (the files of every pipeline, :mod:`esl_mjx.run.run_dir`, plus the sim's own)::

    config.json          the SimConfig, the policy's RunConfig inside it under "run"
    metrics.json         the scores on the arm (train.sim's metrics)
    checkpoints/<step>   end_to_end: orbax {"state": TrainState, "norm": Normaliser}
    best_checkpoint/     end_to_end: the selected parameters (load_policy prefers them)
    train_history.json   end_to_end: per-step loss, diverged arms and clip flags, the selection
    tb/                  end_to_end: TensorBoard scalars (kinematic: in lasa/tb, as every LASA run)
    lasa/                kinematic: the LASA run directory of its training (train.lasa's layout)

:func:`esl_mjx.learn.run_dir.load_policy` reads the policy of either mode from it. Rerunning a
command resumes it; a rerun with another config is refused before any compute
(:func:`prepare_run_dir`) except in the fields of :data:`MAY_DIFFER`, which
change when or how long a run trains, or how it is scored, not what it has trained so far (and
``run.optimiser.steps``, the kinematic LASA steps: train longer). Sim runs of the old layout (the policy's
RunConfig in ``config.json``, the sim's knobs in ``sim_config.json``, scores in ``sim_metrics.json``)
are still read; ``train.sim`` resumes an old end-to-end run (rewriting its ``config.json``, with a
one-line notice) and refuses an old kinematic one, whose LASA files sit where the sim's now go.
"""

from __future__ import annotations

import json
import os
import pathlib
import sys
from typing import Any

from esl_mjx.errors import WorkdirError
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.run_dir import read_policy_config
from esl_mjx.run import run_dir as _run_dir
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.run_dir import CONFIG, LEGACY_SIM_CONFIG, METRICS, flat_keys, nests_run, read_config, read_json
from esl_mjx.sim.config import SimConfig

__all__ = ["MAY_DIFFER", "RUN_MAY_DIFFER", "HISTORY", "LEGACY_METRICS", "prepare_run_dir", "sim_fields",
           "write_metrics"]

MAY_DIFFER = ("steps", "time_budget", "deadline", "checkpoint_every", "remat", "eval_noise", "eval_repeats",
              "eval_points", "init_run", "model_xml")
RUN_MAY_DIFFER = ("optimiser.steps",)
HISTORY = "train_history.json"
LEGACY_METRICS = "sim_metrics.json"  # the old name of metrics.json: still written beside it, for now
# What an old-layout run was checked on, and the values a key missing from its sim_config.json had.
_LEGACY_CHECKED = dict(model="esl", shape="Sshape", seed=0, mode="end_to_end", batch=4, points=97, segments=False)


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(d))  # tuples -> lists, as stored


def _check_legacy(wd: pathlib.Path, config: SimConfig) -> None:
    """Refuses an old-layout run of another config (or of the kinematic mode); rewrites the
    ``config.json`` of an old end-to-end run of this config, so that it resumes in the new layout."""
    old = read_json(wd / LEGACY_SIM_CONFIG)
    for k, default in _LEGACY_CHECKED.items():
        if old.get(k, default) != getattr(config, k):
            raise WorkdirError(f"{str(wd)!r} holds a sim run with {k}={old.get(k)!r}, not {getattr(config, k)!r}")
    if config.mode != "end_to_end":
        raise WorkdirError(f"{str(wd)!r} holds a kinematic sim run of the old layout ({LEGACY_SIM_CONFIG}); "
                           "train it again in a new --workdir (load_policy and eval.sim still read this one)")
    _check_run(wd, read_config(wd, RunConfig), config)
    print(f"note: {str(wd)!r} was written by an older train.sim; its config.json now holds the whole SimConfig",
          file=sys.stderr)
    write_json(wd / CONFIG, config.to_dict())


def _check_run(wd: pathlib.Path, old_run, config: SimConfig) -> None:
    """The workdir rule for the policy's config inside the SimConfig: only :data:`RUN_MAY_DIFFER` may change."""
    old, new = flat_keys(_plain(old_run.to_dict())), flat_keys(_plain(config.run.to_dict()))
    diff = sorted(k for k in new if k not in RUN_MAY_DIFFER and old.get(k) != new[k])
    if diff:
        shown = ", ".join(f"run.{k}: {old.get(k)!r} -> {new[k]!r}" for k in diff[:4])
        raise WorkdirError(f"{str(wd)!r} holds a run of another config ({shown}); use a new --workdir")


def prepare_run_dir(workdir: str | os.PathLike, config: SimConfig) -> pathlib.Path:
    """Creates ``workdir`` and writes ``config.json``, or checks that it holds a run of ``config``
    (:data:`MAY_DIFFER` and ``run.optimiser.steps`` may change); returns its absolute path."""
    wd = pathlib.Path(workdir).absolute()
    if (wd / LEGACY_SIM_CONFIG).is_file() and not nests_run(wd):
        _check_legacy(wd, config)
    elif nests_run(wd):  # (a config.json of anything else is refused by run_dir.prepare_run_dir, typed)
        _check_run(wd, read_config(wd, SimConfig).run, config)
    return _run_dir.prepare_run_dir(wd, config, may_differ=MAY_DIFFER + ("run",))


def sim_fields(run_dir: str | os.PathLike) -> dict[str, Any]:
    """The sim's knobs of a run directory as stored (``{}`` for a LASA run): its ``config.json``
    less the policy's ``run``, or an old-layout run's ``sim_config.json``."""
    wd = pathlib.Path(run_dir)
    read_policy_config(wd)  # CheckpointMissingError / RunFileError naming the run first
    if nests_run(wd):
        return {k: v for k, v in read_json(wd / CONFIG).items() if k != "run"}
    return read_json(wd / LEGACY_SIM_CONFIG) if (wd / LEGACY_SIM_CONFIG).is_file() else {}


def write_metrics(wd: pathlib.Path, metrics: dict[str, Any]) -> None:
    """``metrics.json``, then its copy under the old name ``sim_metrics.json`` (one notice on stderr)."""
    write_json(wd / METRICS, metrics)
    write_json(wd / LEGACY_METRICS, metrics)
    print(f"note: {LEGACY_METRICS} is a copy of {METRICS}, kept for older readers; read {METRICS}", file=sys.stderr)
