"""The tiny training runs that ``bench.reliability`` kills and damages, one of each pipeline: their configs,
their command line (``python -m bench.reliability worker KIND``) and where they keep checkpoints and metrics.

Each is a real run through the pipeline's own code path, small enough to run many times on a CPU: 64
reservoir nodes, a checkpoint every few steps (:data:`CKPT_EVERY`, of :data:`STEPS`).
"""

from __future__ import annotations

import os
import pathlib
import sys

from esl_mjx.run import fault_injection as fi
from esl_mjx.run.run_dir import CHECKPOINTS, METRICS

__all__ = ["ROOT", "KINDS", "CKPT_EVERY", "STEPS", "run_worker", "worker_cmd", "ckpt_dir", "metrics_file", "ckpt_steps",
           "kill_and_resume", "corrupt"]

ROOT = pathlib.Path(__file__).resolve().parents[1]
KINDS = ("lasa", "sim", "multi")
CKPT_EVERY = {"lasa": 5, "sim": 2, "multi": 5}
STEPS = {"lasa": 30, "sim": 8, "multi": 20}


def run_worker(kind: str, workdir: str, progress: bool) -> dict:
    """One tiny run of ``kind`` in ``workdir``. The single-task and multi-task values are pinned here,
    not taken from ``train.configs`` (which is tuned), so the report's runs stay the same."""
    import esl_mjx  # noqa: F401  (XLA flags before JAX starts)

    if kind == "lasa":
        from esl_mjx.learn.config import (DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig,
                                          RunConfig)
        from esl_mjx.learn.pipeline import train_and_evaluate

        cfg = RunConfig(model="esl", shape="Sshape", seed=0, checkpoint_every=CKPT_EVERY[kind],
                        reservoir=ReservoirConfig(spectral_radius=0.5, leak=0.75, input_scale=2.0, n_nodes=64),
                        data=DataConfig(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1),
                        optimiser=OptimiserConfig(lr_peak=1e-3, warmup_steps=10, steps=STEPS[kind],
                                                  decay_steps=STEPS[kind] - 10),
                        readout=ReadoutConfig(ridge=1e-8),
                        evaluation=EvaluationConfig(noise_scales=(0.0, 1.0), noise_repeats=1, latency_repeats=1))
        return train_and_evaluate(cfg, workdir, progress=progress)
    if kind == "sim":
        from esl_mjx.sim.pipeline import train_and_evaluate
        from esl_mjx.sim.point_writer import PointWriter
        from train.configs.sim import default_config

        cfg = default_config(n_nodes=64, steps=STEPS[kind], checkpoint_every=CKPT_EVERY[kind], points=49, batch=4,
                             eval_noise=(0.0, 0.5), eval_points=49, noise=0.1)
        return train_and_evaluate(cfg, workdir, writer=PointWriter(), progress=progress)
    from esl_mjx.learn.config import (DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig,
                                      RunConfig)
    from esl_mjx.multitask.config import MultiTaskConfig
    from esl_mjx.multitask.pipeline import train_and_evaluate

    run = RunConfig(model="esl", shape="CShape", hidden=8, checkpoint_every=CKPT_EVERY[kind],
                    optimiser=OptimiserConfig(steps=STEPS[kind], decay_steps=STEPS[kind] - 10),
                    evaluation=EvaluationConfig(noise_scales=(0.0,), latency_repeats=1),
                    reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
    cfg = MultiTaskConfig(shapes=("C", "L"), run=run, demos_per_step=2, heldout=False, d_model=16, heads=2, depth=1,
                          widths=(4, 8), image_size=16)
    # progress lines go to stderr ("step i/n"), which the fault injector parses
    return train_and_evaluate(cfg, pathlib.Path(workdir), log=lambda m: print(m, file=sys.stderr, flush=True))


def worker_cmd(kind: str, workdir: str | os.PathLike) -> list[str]:
    """The command line of one tiny run (with progress on stderr)."""
    return [sys.executable, "-m", "bench.reliability", "worker", kind, "--workdir", str(workdir), "--progress"]


def ckpt_dir(kind: str, workdir: pathlib.Path) -> pathlib.Path:
    return workdir / CHECKPOINTS  # every pipeline's layout (docs/run_layout.md)


def metrics_file(kind: str, workdir: pathlib.Path) -> pathlib.Path:
    return workdir / METRICS


def ckpt_steps(kind: str, workdir: pathlib.Path) -> list[int]:
    return fi.checkpoint_steps(ckpt_dir(kind, workdir))


def kill_and_resume(kind: str, workdir: pathlib.Path, plan: list[tuple[str, float]], timeout: float = 300.0) -> dict:
    """:func:`esl_mjx.run.fault_injection.kill_and_resume` of the ``kind`` worker in ``workdir``."""
    return fi.kill_and_resume(worker_cmd(kind, workdir), workdir, plan, ckpt_dir=ckpt_dir(kind, workdir),
                              metrics_file=metrics_file(kind, workdir), cwd=ROOT, timeout=timeout)


def corrupt(kind: str, workdir: pathlib.Path, how: str) -> int:
    """Damages the newest checkpoint of a ``kind`` run (``"truncate"`` / ``"delete"``); returns its step."""
    return fi.corrupt_newest(ckpt_dir(kind, workdir), how)
