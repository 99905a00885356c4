"""Default config of the esl model: a ridge readout that comes back after a push, every choice made by inner folds.

Beyond the paper: g_θ = W_lin x + b + MLP(x) with the MLP's and f_θ's last layers zero-initialised and
W_lin, b fitted by ridge regression on the reservoir states of the training demos, of noisy copies of
them whose inputs are displaced and whose targets return to the demo (σ 0.02, and σ ∈ {0.1, 0.2}
beside them), and of the goal held for a second drawing's length. λ and σ are chosen on the training
demos' inner folds by the rule J (mean Fréchet plus 10 per unit of pushed ρ_tail above 0.2). No BPTT
steps: the recovery study's ``dart_mix``, chosen as the default by the rule docs/recovery.md registered
(its 30-shape table is there). :func:`warm_bptt_config` is the earlier default (a λ 1e-3 warm start
and a gentle closed-loop fine-tune, the base of the variants of ``train/configs/variants.py``); why each
of its values: docs/results/esl_recipe.md, "Why each value of `train/configs/`".
"""

from dataclasses import replace

from esl_mjx.learn.config import RunConfig
from train.configs import base_config

__all__ = ["WARM_RIDGE", "WARM_RIDGES", "WARM_SCORE_NOISE", "FEEDBACK", "FINETUNE_LR", "FINETUNE", "ESL_RESERVOIR",
           "CV_RIDGES", "RECOVERY_READOUT", "RECOVERY_DATA", "warm_bptt_config", "default_config"]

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


# λ of a ridge readout chosen by leave-one-out inside the training demos (never the scored ones).
CV_RIDGES = dict(warm_ridges=(0.1, 1.0, 10.0, 100.0, 1000.0), ridge_selection="inner_folds")
# The recovery study's dart_mix: 8 noisy copies at σ ∈ {0.1, 0.2} beside the 0.02 ones, (σ, λ) by the rule J.
RECOVERY_READOUT = dict(CV_RIDGES, warm_noises=(0.1, 0.2), warm_noise_field="extra_noise", ridge_rule="recovery")
# The goal held a second drawing's length (42 windows, not 21): the stop the paper says its model lacks.
RECOVERY_DATA = dict(n_windows=42)


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    """The ridge readout of :data:`RECOVERY_READOUT` on :func:`warm_bptt_config`'s reservoir, no BPTT steps."""
    base = warm_bptt_config(shape, seed)
    return replace(base, readout=replace(base.readout, **RECOVERY_READOUT), optimiser=replace(base.optimiser, steps=0),
                   data=replace(base.data, **RECOVERY_DATA))


def warm_bptt_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    """The earlier default: the λ 1e-3 ridge warm start, then 200 closed-loop BPTT steps at peak 1e-8."""
    base = base_config("esl", shape, seed)
    return replace(base, reservoir=replace(base.reservoir, **ESL_RESERVOIR),
                   optimiser=replace(base.optimiser, **FINETUNE, **FINETUNE_LR),
                   bptt=replace(base.bptt, feedback=FEEDBACK),
                   readout=replace(base.readout, kind="linear+mlp", warm_start=True, ridge=WARM_RIDGE,
                                   warm_ridges=WARM_RIDGES, warm_score_noise=WARM_SCORE_NOISE))
