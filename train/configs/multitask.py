"""Default config of the multi-task runs (paper, Table 2; measured in docs/results/multitask.md).

The paper's App. C run (full batch: all 7 demos of every shape per step), with the single-task
runs' training data (``TRAINING_DATA``: input noise on every fed-back window) and, for the ESL, the
warm-started readout and the BPTT fine-tune below. Every choice a run makes (reservoir values and λ
of the ridge fits, BPTT rate and steps) is made on its training demos alone
(``esl_mjx/multitask/{reservoir,ridge,recipe}_selection.py``).
"""

from dataclasses import replace

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import ReservoirConfig
from esl_mjx.multitask.config import MultiTaskConfig, resolve_shapes
from esl_mjx.multitask.reservoir_selection import RESERVOIR_KEYS
from train.configs import base_config
from train.configs.esl import ESL_RESERVOIR

__all__ = ["ESL_RIDGES", "ESN_RIDGES", "RESERVOIR_GRID", "ESL_READOUT", "ESL_BPTT", "BPTT_LRS", "VAL_EVERY",
           "default_config"]

# λ of the ridge fits, chosen by leave-one-demo-out inside the training demos: the ESL warm start's linear
# path (on the states its random, unzeroed conditioner drives) and the ESN's readout. λ 1e-3 alone (the
# earlier default, kept in the grid) interpolated the training demos (docs/results/multitask.md).
ESL_RIDGES = (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1000.0)
# The ESN's grid reaches 1e4: at 1e-8 … 100 its inner folds chose the largest λ, 100, on every probe fold.
ESN_RIDGES = (1e-8, 1e-6, 1e-4, 1e-2, 1.0, 100.0, 1e3, 1e4)
_CV = dict(ridge_selection="inner_folds")
# The reservoir values of the ridge fits (ESN, ESL warm start), chosen with λ on the same inner folds
# (esl_mjx/multitask/reservoir_selection.py): the paper's App. C multi-task values (RunConfig's defaults)
# and the single-task ESL's (train/configs/esl.py), as (spectral radius, leak, input scale).
RESERVOIR_GRID = (tuple(getattr(ReservoirConfig, k) for k in RESERVOIR_KEYS),
                  tuple(ESL_RESERVOIR[k] for k in RESERVOIR_KEYS))
# ESL: BPTT from that warm start with the linear path frozen (Adam moves each of its 5000-wide fan-in
# weights by ~lr, coherently: every unfrozen fine-tune diverged, even at peak 1e-6), the conditioner
# (ResNet, attention, pen MLP) and the MLP branch trained, teacher forced with the input noise above
# (ESL_READOUT: the readout's fields, ESL_BPTT: the optimiser's).
ESL_READOUT = dict(kind="linear+mlp", warm_start=True, warm_ridges=ESL_RIDGES, **_CV)
ESL_BPTT = dict(steps=600, lr_peak=1e-3, module_lr=(("readout.linear", 0.0),))
# The peak rate and the step count are chosen on an inner validation demo (the last training demo of every
# shape), step 0 (the warm start) included: the schedule is App. C's shape scaled to each peak.
# Run by default: it kept 0 steps on the paper's protocol, 300-500 on 6 of 7 held-out folds (docs/results/multitask.md).
BPTT_LRS = (3e-4, 1e-3, 3e-3)
VAL_EVERY = 100
PAPER_STEPS = 2010
LATENCY_REPEATS = 20  # drawings timed per run (median)


def default_config(model: str = "esl", shapes: str = "paper", seed: int = 0, steps: int | None = None,
                   heldout: bool = False, protocol: str = "train", fold: int | None = None,
                   refit_every: int = 0, val_demos: int = 1, bptt_lrs: tuple[float, ...] | None = None
                   ) -> MultiTaskConfig:
    """The run of ``model`` on ``shapes`` (``"paper"``, ``"all"`` or names); ``steps`` ``None``: the
    model's default (2010; the ESL's at most 600, chosen on a validation demo; ``steps=0``: the ESL's
    warm start alone). A shorter run keeps the schedule's shape: it decays over the steps left after
    the warmup. ``protocol``, ``fold``: :mod:`esl_mjx.learn.protocol` (refused at construction when
    bad); ``heldout`` (the legacy demo-6 model, off by default) applies to the train protocol only. ``refit_every`` (ESL):
    refit its frozen linear path every that many BPTT steps (:attr:`MultiTaskConfig.refit_every`; 0, the
    default: never). ``val_demos``, ``bptt_lrs`` (ESL): the recipe's validation demos
    (:attr:`MultiTaskConfig.val_demos`) and peak rates (``None``: :data:`BPTT_LRS`)."""
    names = resolve_shapes(shapes)
    if model != "esl" and (val_demos != 1 or bptt_lrs is not None):
        raise InvalidConfigError(f"model={model!r}: val_demos and bptt_lrs choose the ESL's BPTT recipe")
    base = base_config(model, names[0], seed)
    readout = ESL_READOUT if model == "esl" else dict(warm_ridges=ESN_RIDGES, **_CV) if model == "esn" else {}
    optimiser = dict(ESL_BPTT) if model == "esl" else {}
    optimiser["steps"] = optimiser.get("steps", PAPER_STEPS) if steps is None else steps
    if optimiser["steps"] < PAPER_STEPS:
        optimiser["decay_steps"] = max(1, optimiser["steps"] - base.optimiser.warmup_steps)
    run = replace(base, protocol=protocol, fold=fold, readout=replace(base.readout, **readout),
                  optimiser=replace(base.optimiser, **optimiser),
                  evaluation=replace(base.evaluation, latency_repeats=LATENCY_REPEATS))
    bptt = model == "esl" and run.optimiser.steps > 0
    return MultiTaskConfig(shapes=names, run=run, demos_per_step=7,
                           reservoir_grid=RESERVOIR_GRID if model in ("esl", "esn") else (),
                           heldout=heldout and protocol == "train", zero_conditioner=model != "esl",
                           bptt_lrs=(BPTT_LRS if bptt_lrs is None else tuple(bptt_lrs)) if bptt else (),
                           val_every=min(VAL_EVERY, run.optimiser.steps) if bptt else VAL_EVERY,
                           refit_every=refit_every, val_demos=val_demos)
