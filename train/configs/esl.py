"""Default config of the esl model (reservoir values: see docs/results.md, grid search).

Beyond the paper (docs/results.md, "ESL warm start"): g_θ = W_lin x + b + MLP(x) with the
MLP's and f_θ's last layers zero-initialised, W_lin and b fitted by the ESN's ridge regression
before BPTT, and a lower peak learning rate for that fine-tune (``FINETUNE_LR``).
"""

from esl_mjx.run_config import RunConfig
from train.configs import ESN_RIDGE, RESERVOIR, SCHEDULE, TRAINING_DATA  # noqa: F401

# Measured on S, seed 0 (docs/results.md): warm start at the ESN's ridge 1e-8 -> Fréchet 0.139, but any
# BPTT fine-tune of that interpolant diverges in closed loop (200 steps, peak 1e-5: 27579); ridge 1e-3 ->
# 1.72 and ~1000x less noise-sensitive; fine-tune peak 1e-5 -> 2.13, 1e-4 (ridge 1e-2) -> 4.71 (from 2.03).
WARM_RIDGE = 1e-3
# Tried after Table 1 (docs/results.md): pick λ per run from (1e-4, 1e-3, 1e-2) by the warm start's closed-loop
# Fréchet. It picks 1e-4 everywhere (warm start 0.80-1.53) but the fine-tune then loses more (C: 0.80 -> 2.06):
# worse than the fixed 1e-3 after BPTT, so it is off (RunConfig.warm_ridges; () = use `ridge`).
WARM_RIDGES = ()
FINETUNE_LR = 1e-6  # peak of the warmup-cosine schedule (the paper's 1e-3 is for training from scratch)
FINETUNE = dict(steps=200, warmup_steps=10, decay_steps=190)


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    return RunConfig(model="esl", shape=shape, seed=seed, **TRAINING_DATA, **RESERVOIR, **FINETUNE,
                     readout="linear+mlp", warm_start=True, ridge=WARM_RIDGE, warm_ridges=WARM_RIDGES,
                     lr_peak=FINETUNE_LR)
