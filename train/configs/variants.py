"""Named single-task recipes for sweeps (``python -m train.sweep``): the table's models and the
ESL variants tried on the held-out protocol (docs/results/heldout.md and docs/results/variants.md say what each scored).

Every variant is a function ``(shape, seed) -> RunConfig``; none reads the scored demos.
"""

from __future__ import annotations

import dataclasses

from esl_mjx.learn.config import RunConfig
from train.configs import get_config
from train.configs.esl import CV_RIDGES, RECOVERY_DATA, RECOVERY_READOUT, warm_bptt_config

__all__ = ["INNER_FOLDS", "VARIANTS", "variant"]


def _of(model, **parts):
    """The variant ``(shape, seed) -> RunConfig``: ``train/configs``' ``model`` config with each named part's
    fields changed (``optimiser=dict(steps=0)``: ``replace(cfg, optimiser=replace(cfg.optimiser, steps=0))``);
    a part given as a value (``hidden=8``) is a field of the RunConfig itself. ``model`` may also be a
    function ``(shape, seed) -> RunConfig``."""
    def make(shape, seed):
        cfg = model(shape, seed) if callable(model) else get_config(model, shape, seed)
        return dataclasses.replace(cfg, **{k: dataclasses.replace(getattr(cfg, k), **v) if isinstance(v, dict) else v
                                           for k, v in parts.items()})
    return make


def _esl(**parts):  # the ESL variants change the earlier default, so that each names all it changes
    return _of(warm_bptt_config, **parts)


# BPTT of the residual branches on the closed-loop drawing: the ridge-fitted linear path frozen
# (Adam moves each of its 5000-wide fan-in weights by ~lr, which adds up coherently), f_θ and the
# MLP branch at the paper's peak, with noise on the fed-back points and the start.
_RESIDUAL_STEPS = dict(lr_init=1e-7, lr_peak=1e-3, lr_end=1e-5, steps=1010, warmup_steps=10, decay_steps=1000,
                       module_lr=(("readout.linear", 0.0),))
_RESIDUAL = dict(bptt=dict(feedback="rollout"), data=dict(input_noise=0.05, start_noise=0.1))

# BPTT of f_θ and the MLP branch from the inner-fold ridge warm start, on the closed-loop drawing's loss
# (the linear path frozen), 300 steps at peak 1e-4; "_mix" also trains on mixtures of pairs of demos.
_BPTT = dict(readout=CV_RIDGES, bptt=dict(feedback="rollout"),
             optimiser=dict(lr_init=1e-7, lr_peak=1e-4, lr_end=1e-5, steps=300, warmup_steps=10, decay_steps=290,
                            module_lr=(("readout.linear", 0.0),)))

# Variable projection (esl_mjx.learn.inner_folds): from the inner-fold ridge warm start, f_θ trained by BPTT
# through each training demo's closed-loop drawing by the ridge readout of the other training demos;
# the paper's peak 1e-3 and its schedule's shape over 100 steps (the inner loss flattens by then).
# Each entry: a part's fields (``INNER_FOLDS["optimiser"]``: the OptimiserConfig's).
INNER_FOLDS = dict(readout=CV_RIDGES, bptt=dict(objective="inner_folds"),
                   optimiser=dict(lr_init=1e-7, lr_peak=1e-3, lr_end=1e-5, steps=100, warmup_steps=10, decay_steps=90,
                                  module_lr=(("readout", 0.0),)))
_NO_STEPS = dict(steps=0)

VARIANTS = {
    "esl": lambda shape, seed: get_config("esl", shape, seed),  # = esl_dart_mix
    "esl_warm_bptt": warm_bptt_config,  # the default before the recovery study's table (docs/recovery.md)
    "esn": lambda shape, seed: get_config("esn", shape, seed),
    "ff": lambda shape, seed: get_config("ff", shape, seed),
    "ff_ens": lambda shape, seed: get_config("ff_ens", shape, seed),
    "paper": lambda shape, seed: RunConfig(model="esl", shape=shape, seed=seed),  # Alg. 1 with App. C's values
    "esl_cv": _esl(readout=CV_RIDGES, optimiser=_NO_STEPS),
    "esn_cv": _of("esn", readout=dict(warm_ridges=(1e-8, 1e-6, 1e-4, 1e-2, 1.0, 100.0), ridge_selection="inner_folds")),
    # The demo's end point held for a second drawing's length (42 windows, not 21): trains the stop
    # the paper says its model lacks (docs/results/heldout.md, "Convergence").
    "esl_cv_stop": _esl(readout=CV_RIDGES, optimiser=_NO_STEPS, data=RECOVERY_DATA),
    "ff_stop": _of("ff", data=RECOVERY_DATA),
    "ff_ens_stop": _of("ff_ens", data=RECOVERY_DATA),
    # Every training demo also moved onto every other's start, the move fading out toward the goal
    # (esl_mjx.data.transplant; 6 demos -> 36): the prior of the no-model "shifted mean" baseline, from
    # the training demos only. Registered, with the FF pair, before any run (docs/results/variants.md).
    "esl_cv_tp": _esl(readout=CV_RIDGES, optimiser=_NO_STEPS, data=dict(start_transplants=True)),
    "ff_tp": _of("ff", data=dict(start_transplants=True)),
    "ff_ens_tp": _of("ff_ens", data=dict(start_transplants=True)),
    "esl_vp": _esl(**INNER_FOLDS),
    # The same with its steps chosen on an inner demo (esl_mjx.learn.step_selection): every 10 steps and
    # step 0, by the last training demo's closed-loop Fréchet; the objective runs on the other demos.
    "esl_vp_sel": _esl(**{**INNER_FOLDS, "bptt": dict(objective="inner_folds", selection="inner_demo")},
                       checkpoint_every=10),
    # The same with f_θ's hidden layer 8 wide instead of 48 (45 k weights instead of 245 k): fewer weights to
    # fit six inner folds with (docs/results/variants.md: "Variable projection with a smaller f_θ").
    "esl_vp_h8": _esl(**INNER_FOLDS, hidden=8),
    # The same with each inner-fold drawing scored by the soft-DTW divergence of its path (timing not
    # charged, as by the Fréchet score; esl_mjx.learn.soft_dtw), γ 1e-3 model units² (a ~0.03-unit
    # misalignment, about 0.7 LASA units) fixed before any run (docs/results/variants.md).
    "esl_vp_sdtw": _esl(**{**INNER_FOLDS, "bptt": dict(objective="inner_folds", inner_loss="soft_dtw",
                                                       soft_dtw_gamma=1e-3)}),
    # The recovery study's `dart` (docs/recovery.md): the goal held a second drawing's length, the 8 noisy
    # copies at σ ∈ {0.05, 0.1, 0.2} model units (displaced inputs, clean targets), (σ, λ) chosen by inner
    # folds under the rule J (mean Fréchet plus 10 per unit of pushed ρ_tail above 0.2).
    "esl_dart": _esl(readout={**CV_RIDGES, "warm_noises": (0.05, 0.1, 0.2), "ridge_rule": "recovery"},
                     optimiser=_NO_STEPS, data=RECOVERY_DATA),
    # The recovery study's `dart_mix` (round 2): the 8 copies at 0.02 kept and 8 more at σ ∈ {0.1, 0.2} beside them.
    "esl_dart_mix": _esl(readout=RECOVERY_READOUT, optimiser=_NO_STEPS, data=RECOVERY_DATA),
    # What BPTT adds to it (docs/recovery.md): _BPTT's 300 closed-loop steps of f_θ and the MLP branch
    # (the ridge-fitted linear path frozen) from the dart_mix readout, with its fed-back noise.
    "esl_dart_bptt": _esl(readout=RECOVERY_READOUT, data=RECOVERY_DATA, bptt=_BPTT["bptt"], optimiser=_BPTT["optimiser"]),
    "esl_bptt": _esl(**_BPTT),
    "esl_bptt_mix": _esl(**_BPTT, data=dict(mixup=True)),
    "esl_ws_l1": _esl(readout=dict(ridge=1.0), optimiser=_NO_STEPS),
    "esl_ws_l100": _esl(readout=dict(ridge=100.0), optimiser=_NO_STEPS),
    "esl_ws_l1e4": _esl(readout=dict(ridge=1e4), optimiser=_NO_STEPS),
    "esl_res": _esl(**_RESIDUAL, optimiser=_RESIDUAL_STEPS),
    "esl_res_l1_lr4": _esl(**_RESIDUAL, optimiser={**_RESIDUAL_STEPS, "lr_peak": 1e-4}, readout=dict(ridge=1.0)),
    "esl_res_l100_lr4": _esl(**_RESIDUAL, optimiser={**_RESIDUAL_STEPS, "lr_peak": 1e-4}, readout=dict(ridge=100.0)),
    "esl_res_l100_lr5": _esl(**_RESIDUAL, optimiser={**_RESIDUAL_STEPS, "lr_peak": 1e-5, "lr_end": 1e-6},
                             readout=dict(ridge=100.0)),
    "esl_all_l100_lr4": _esl(**_RESIDUAL, optimiser={**_RESIDUAL_STEPS, "lr_peak": 1e-4,
                                                     "module_lr": (("readout.linear", 1e-2),)},
                             readout=dict(ridge=100.0)),
}


def variant(name: str, shape: str, seed: int) -> RunConfig:
    """The config of variant ``name``; an unknown name is an :class:`InvalidConfigError`."""
    if name not in VARIANTS:
        from esl_mjx.errors import InvalidConfigError

        raise InvalidConfigError(f"unknown variant {name!r}; valid: {', '.join(VARIANTS)}")
    return VARIANTS[name](shape, seed)
