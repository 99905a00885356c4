"""Default config of the multi-task runs (paper, Table 2; measured in docs/results_multitask.md).

The paper's App. C run (full batch: all 7 demos of every shape per step), with the single-task
runs' training data (``TRAINING_DATA``) and, for the ESL, the warm-started readout below.
"""

from esl_mjx.learn.config import RunConfig
from esl_mjx.multitask.config import MultiTaskConfig, resolve_shapes
from train.configs import TRAINING_DATA

__all__ = ["ESL_WARM", "default_config"]

# ESL: g_θ's linear path fitted by ridge (λ 1e-3) on the states the random, unzeroed conditioner
# drives, and no BPTT: every fine-tune tried diverged (docs/results_multitask.md, "Measured on the way").
ESL_WARM = dict(readout="linear+mlp", warm_start=True, ridge=1e-3, steps=0, lr_peak=1e-6)
PAPER_STEPS = 2010
LATENCY_REPEATS = 20  # drawings timed per run (median)


def default_config(model: str = "esl", shapes: str = "paper", seed: int = 0, steps: int | None = None,
                   heldout: bool = True, protocol: str = "train", fold: int | None = None) -> MultiTaskConfig:
    """The run of ``model`` on ``shapes`` (``"paper"``, ``"all"`` or names); ``steps`` ``None``: the
    model's default (2010, the ESL's 0). A shorter run keeps the schedule's shape: it decays over
    the steps left after the warmup. ``protocol``, ``fold``: :mod:`esl_mjx.learn.protocol` (refused at
    construction when bad); ``heldout`` (the legacy demo-6 model) applies to the train protocol only."""
    names = resolve_shapes(shapes)
    run = dict(model=model, shape=names[0], seed=seed, latency_repeats=LATENCY_REPEATS, **TRAINING_DATA,
               **(ESL_WARM if model == "esl" else {}), protocol=protocol, fold=fold)
    run["steps"] = run.get("steps", PAPER_STEPS) if steps is None else steps
    if run["steps"] < PAPER_STEPS:
        run["decay_steps"] = max(1, run["steps"] - RunConfig.warmup_steps)
    return MultiTaskConfig(shapes=names, run=RunConfig(**run), demos_per_step=7,
                           heldout=heldout and protocol == "train",
                           zero_conditioner=model != "esl")
