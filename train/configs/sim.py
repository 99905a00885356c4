"""Configs as code for ``train.sim``: the CPU default and the GPU study, as :class:`SimConfig`.

``default_config()`` is small enough for a 2-core CPU (a 97-point drawing, 4 arms, a few
steps); ``gpu_config()`` is the H100 study (whole 1000-point drawings, 64 arms). The policy's
own config (``SimConfig.run``) is its model's ``train/configs/<model>.py`` default, with the
kinematic LASA steps (``lasa_steps``) and the reservoir size (``n_nodes``, for from-scratch
smoke runs) applied.
"""

from __future__ import annotations

import dataclasses

from esl_mjx.sim.config import SimConfig
from train.configs import get_config

__all__ = ["GPU", "default_config", "gpu_config"]

# The GPU study's values beside the CPU defaults: whole drawings, 64 arms, 40 end-to-end steps,
# the evaluation at 5 noise levels with 4 draws per demo.
GPU = dict(batch=64, points=1000, steps=40, warmup_steps=4, checkpoint_every=20,
           eval_noise=(0.0, 0.005, 0.01, 0.02, 0.05), eval_repeats=4)


def default_config(model: str = "esl", shape: str = "Sshape", seed: int = 0, *, lasa_steps: int | None = None,
                   n_nodes: int | None = None, **overrides) -> SimConfig:
    """The CPU smoke configuration (a few minutes on 2 cores), with ``overrides`` of SimConfig fields.

    >>> c = default_config("ff", seed=2, lasa_steps=30, batch=8)
    >>> c.model, c.seed, c.run.optimiser.steps, c.batch
    ('ff', 2, 30, 8)
    """
    run = get_config(model, shape, seed)
    if lasa_steps is not None:
        run = dataclasses.replace(run, optimiser=dataclasses.replace(run.optimiser, steps=lasa_steps))
    if n_nodes is not None:
        run = dataclasses.replace(run, reservoir=dataclasses.replace(run.reservoir, n_nodes=n_nodes))
    return SimConfig(run=run, **overrides)


def gpu_config(model: str = "esl", shape: str = "Sshape", seed: int = 0, **overrides) -> SimConfig:
    """The H100 study (:data:`GPU` over the CPU default), with ``overrides`` applied."""
    return default_config(model, shape, seed, **{**GPU, **overrides})
