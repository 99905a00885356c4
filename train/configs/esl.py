"""Default config of the esl model (reservoir values: see docs/results.md, grid search).

Beyond the paper (docs/results.md, "ESL warm start"): g_θ = W_lin x + b + MLP(x) with the
MLP's and f_θ's last layers zero-initialised, W_lin and b fitted by the ESN's ridge regression
before BPTT, and a lower peak learning rate for that fine-tune (``FINETUNE_LR``).
"""

from esl_mjx.run_config import RunConfig
from train.configs import ESN_RIDGE, RESERVOIR, SCHEDULE, TRAINING_DATA  # noqa: F401

FINETUNE_LR = 1e-4  # peak of the warmup-cosine schedule (the paper's 1e-3 is for training from scratch)


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    return RunConfig(model="esl", shape=shape, seed=seed, **TRAINING_DATA, **RESERVOIR, **SCHEDULE,
                     readout="linear+mlp", warm_start=True, ridge=ESN_RIDGE, lr_peak=FINETUNE_LR)
