"""Default config of the ff_ens model: the shared training data and gradient schedule (docs/results/single_task.md, "Protocol")."""

from dataclasses import replace

from esl_mjx.learn.config import RunConfig
from train.configs import SCHEDULE, base_config

__all__ = ["default_config"]


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    base = base_config("ff_ens", shape, seed)
    return replace(base, optimiser=replace(base.optimiser, **SCHEDULE))
