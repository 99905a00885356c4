"""Config of ``train.story``: the ESL's default (``train/configs/esl.py``) on a small CPU budget."""

from __future__ import annotations

import dataclasses

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import RunConfig

__all__ = ["story_config"]


def story_config(shape: str = "Sshape", seed: int = 0, nodes: int = 1000, steps: int | None = None) -> RunConfig:
    """The ESL config of the story: the model's default with ``nodes`` reservoir nodes (paper: 5000) and
    ``steps`` BPTT steps after the warm start (None: the default's); ``shape`` is a ``panda_write`` task
    name or alias."""
    import tasks
    from train.configs import get_config

    if nodes < 10:
        raise InvalidConfigError(f"--nodes {nodes} must be >= 10")
    if steps is not None and steps < 0:
        raise InvalidConfigError(f"--steps {steps} must be >= 0")
    cfg = get_config("esl", tasks.resolve_task("panda_write", shape), seed)
    steps = cfg.optimiser.steps if steps is None else steps
    return dataclasses.replace(
        cfg, checkpoint_every=max(steps, 1), reservoir=dataclasses.replace(cfg.reservoir, n_nodes=nodes),
        optimiser=dataclasses.replace(cfg.optimiser, steps=steps,
                                      decay_steps=max(steps - cfg.optimiser.warmup_steps, 1)),
        evaluation=dataclasses.replace(cfg.evaluation, noise_scales=(0.0, 1.0), noise_repeats=1, latency_repeats=10),
    )  # fmt: skip
