"""Default config of the ff model: the shared training data and gradient schedule (docs/results/single_task.md, "Protocol")."""

from esl_mjx.learn.config import RunConfig
from train.configs import SCHEDULE, TRAINING_DATA

__all__ = ["default_config"]


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    return RunConfig(model="ff", shape=shape, seed=seed, **TRAINING_DATA, **SCHEDULE)
