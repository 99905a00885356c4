"""Default config of the esl model: the ESN's ridge fit as a warm start, then a gentle closed-loop BPTT fine-tune.

Beyond the paper: g_θ = W_lin x + b + MLP(x) with the MLP's and f_θ's last layers zero-initialised,
W_lin and b fitted by the ESN's ridge regression before BPTT, then a BPTT fine-tune of the
closed-loop drawing's loss. Why each value: docs/results/esl_recipe.md, "Why each value of `train/configs/`".
"""

from dataclasses import replace

from esl_mjx.learn.config import RunConfig
from train.configs import base_config

__all__ = ["WARM_RIDGE", "WARM_RIDGES", "WARM_SCORE_NOISE", "FEEDBACK", "FINETUNE_LR", "FINETUNE", "ESL_RESERVOIR",
           "default_config"]

# λ 1e-3, not the ESN's 1e-8: the 1e-8 interpolant diverges under any fine-tune and under feedback noise.
WARM_RIDGE = 1e-3
# No λ per run: picking it by score chose brittle readouts or lost S (not better overall).
WARM_RIDGES = ()
WARM_SCORE_NOISE = (0.0,)
# BPTT through the fed-back points (the drawing's own loss); teacher or stopped-gradient losses drift.
FEEDBACK = "rollout"
# Peak 1e-8: Adam's ~lr step on each of 480k weights adds up coherently over a 5000-wide fan-in.
FINETUNE_LR = dict(lr_init=1e-10, lr_peak=1e-8, lr_end=1e-9)
FINETUNE = dict(steps=200, warmup_steps=10, decay_steps=190)
# The grid scored at the warm start's λ 1e-3: spectral radius 0.95 is best on S, C and L; leak 0.75 stays robust.
ESL_RESERVOIR = dict(spectral_radius=0.95, leak=0.75, input_scale=2.0)


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    base = base_config("esl", shape, seed)
    return replace(base, reservoir=replace(base.reservoir, **ESL_RESERVOIR),
                   optimiser=replace(base.optimiser, **FINETUNE, **FINETUNE_LR),
                   bptt=replace(base.bptt, feedback=FEEDBACK),
                   readout=replace(base.readout, kind="linear+mlp", warm_start=True, ridge=WARM_RIDGE,
                                   warm_ridges=WARM_RIDGES, warm_score_noise=WARM_SCORE_NOISE))
