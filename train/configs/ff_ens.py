"""Default config of the ff_ens model (reservoir values: see docs/results.md, grid search)."""

from esl_mjx.learn.config import RunConfig
from train.configs import ESN_RIDGE, RESERVOIR, SCHEDULE, TRAINING_DATA  # noqa: F401


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    return RunConfig(model="ff_ens", shape=shape, seed=seed, **TRAINING_DATA, **SCHEDULE)
