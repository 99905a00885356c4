"""Default config of the esl model (its own reservoir values, ``ESL_RESERVOIR``: docs/results.md, Table 1).

Beyond the paper (docs/results.md, "ESL warm start"): g_θ = W_lin x + b + MLP(x) with the
MLP's and f_θ's last layers zero-initialised, W_lin and b fitted by the ESN's ridge regression
before BPTT (λ 1e-3), then a BPTT fine-tune of the closed-loop
drawing's loss at a low peak learning rate (``FINETUNE_LR``; why so low: below).
"""

from esl_mjx.learn.config import RunConfig
from train.configs import ESN_RIDGE, SCHEDULE, TRAINING_DATA  # noqa: F401

# Measured on S, seed 0, with the shared reservoir (spectral radius 0.5; docs/results.md): warm start at the ESN's ridge 1e-8 -> Fréchet 0.139, but any
# BPTT fine-tune of that interpolant diverges in closed loop (200 steps, peak 1e-5: 27579); ridge 1e-3 ->
# 1.72 and ~1000x less noise-sensitive; fine-tune peak 1e-5 -> 2.13, 1e-4 (ridge 1e-2) -> 4.71 (from 2.03).
WARM_RIDGE = 1e-3
# λ per run is off (WARM_RIDGES = ()): tried in session 2 (docs/results.md, "Ridge λ, input noise and
# robustness"). Scored by clean Fréchet it picks brittle readouts (λ 1e-4, L seed 0: 1.49 clean, 17.4 at
# feedback noise 1.0); scored by Fréchet averaged over feedback noise 0 and 1 (RunConfig.warm_score_noise)
# with the ESL's input noise at 0.04, it reached L 1.649 / 1.916 and C 1.268 / 1.361 (seeds 0 / 1) but lost
# S (1.875 / 1.891 vs 1.699 / 1.663 here): not better overall, so the table keeps λ 1e-3 at input noise 0.02.
WARM_RIDGES = ()
WARM_SCORE_NOISE = (0.0,)
# The fine-tune (session 2, L seed 0, λ 1e-3 warm start 1.874): Adam moves every one of the readout's
# 480k weights by ~lr per step, and a 5000-wide fan-in adds those up coherently, so at peak 1e-6 the
# ridge readout moves by tenths of a model unit: teacher-forced loss 2.14, closed loop ("closed",
# gradient stopped at the feedback) 64.4, rollout loss 2.93; peak 1e-7 rollout 1.909; peak 1e-8
# rollout 1.863 (teacher 1.882). So: the closed-loop (rollout) loss, BPTT through the fed-back
# points, at peak 1e-8.
FEEDBACK = "rollout"
FINETUNE_LR = dict(lr_init=1e-10, lr_peak=1e-8, lr_end=1e-9)
FINETUNE = dict(steps=200, warmup_steps=10, decay_steps=190)


# The ESL's own reservoir values (session 3): the same per-shape grid (`python -m train.grid --shape X`,
# docs/grid/esn_{S,C,L}.json) scored at the ridge penalty of the ESL's warm start (λ 1e-3) instead of
# the ESN's 1e-8. At 1e-3 the shared RESERVOIR (spectral radius 0.5) warm-starts at S / C / L 1.72 /
# 1.35 / 1.87; spectral radius 0.95 is the best value on all three shapes (leak 1.0: 1.16 / 0.50 /
# 1.14, but feedback noise 0.5 sends S to 30.2; leak 0.75: 1.23 / 0.49 / 1.24, and at noise 0.5 / 1.0
# S 2.54 / 5.33 vs 3.79 / 7.37 with the shared values — worse only at noise >= 2: 50.5 vs 17.2).
ESL_RESERVOIR = dict(spectral_radius=0.95, leak=0.75, input_scale=2.0)


def default_config(shape: str = "Sshape", seed: int = 0) -> RunConfig:
    return RunConfig(model="esl", shape=shape, seed=seed, **TRAINING_DATA, **ESL_RESERVOIR, **FINETUNE,
                     readout="linear+mlp", warm_start=True, ridge=WARM_RIDGE, warm_ridges=WARM_RIDGES,
                     warm_score_noise=WARM_SCORE_NOISE, feedback=FEEDBACK, **FINETUNE_LR)
