"""Configs as code for ``train.sim`` / ``eval.sim``: :class:`SimConfig`, CPU and GPU defaults.

``default_config()`` is small enough for this 2-core CPU (a 97-point drawing, 4 arms,
a few steps); ``gpu_config()`` is the H100 study (full 1000-point drawings, 64 arms).
Joint noise ``noise`` is the writer's ``qpos_noise`` (rad, added to the simulated joint
positions at every control step); ``ctrl_noise`` is off unless set.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import MODELS

__all__ = ["MODES", "TRAIN_MODULES", "SimConfig", "default_config", "gpu_config", "build_writer"]

MODES = ("kinematic", "end_to_end")
TRAIN_MODULES = ("embed", "readout")  # f_θ (input network) and g_θ (readout) of every learnable model


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Every knob of one ``train.sim`` run."""

    model: str = "esl"
    shape: str = "Sshape"
    seed: int = 0
    mode: str = "end_to_end"
    batch: int = 4  # arms per step (demo i % 7, each its own noise key)
    noise: float = 0.01  # rad, joint-position noise during training
    ctrl_noise: float = 0.0  # rad, actuator-target noise
    points: int = 97  # pen points compared per drawing (1000: the whole demo)
    # end_to_end: each arm draws a random ``points``-long segment of its demo (starting at a policy query,
    # the reservoir burned in on the demo before it) instead of the first ``points``: truncated BPTT
    # that covers the whole drawing at the cost of ``points``.
    segments: bool = False
    steps: int = 3  # end-to-end gradient steps
    lasa_steps: int | None = None  # kinematic training steps (None: train.configs default, 2010)
    n_nodes: int | None = None  # reservoir size override for from-scratch smoke runs
    # Optimiser: the paper's recipe (AdamW, clip 1.0), warmup-cosine at a fine-tuning peak.
    lr_peak: float = 1e-4
    lr_end: float | None = None  # None: lr_peak / 10 (a fixed floor above a low peak would decay upwards)
    warmup_steps: int = 2
    weight_decay: float = 1e-4
    clip_norm: float = 1.0
    # end_to_end: the top-level modules fine-tuned (() = all). ("embed",) trains the input network f_θ
    # only: its fan-in is 48, so it tolerates a learning rate ~1000x higher than the 5000-wide readout.
    train_modules: tuple[str, ...] = ()
    remat: bool = True  # jax.checkpoint per policy query
    time_budget: float | None = None  # end_to_end: seconds of steps (after the first) before stopping early
    deadline: float | None = None  # end_to_end: Unix time after which no further step starts
    select_best: bool = True  # end_to_end: evaluate the parameters of the best training score (step 0 included)
    # Selection score of a step: its masked loss + diverged_penalty x the fraction of arms that diverged
    # (the masked loss alone would prefer parameters whose hard arms diverge and drop out of it).
    diverged_penalty: float = 1.0
    # select_batch > 0: score candidates on one fixed batch of that many arms (its own noise keys and
    # segments, the same at every candidate) every select_every steps, instead of on each step's own
    # training batch, whose loss varies more between batches (0.09-0.23 on the H100, session 4) than
    # between parameters: that selection mostly picked an easy batch.
    select_batch: int = 0
    select_every: int = 5
    checkpoint_every: int = 10
    # Evaluation on the arm after training.
    eval_noise: tuple[float, ...] = (0.0, 0.01)
    eval_repeats: int = 1  # noise samples per demo
    eval_points: int | None = None  # None: same as ``points``
    init_run: str | None = None  # kinematic run to fine-tune (end_to_end)
    model_xml: str | None = None  # stripped standalone writer XML (no Menagerie)

    def __post_init__(self):
        def bad(name, why):
            raise InvalidConfigError(f"SimConfig.{name}={getattr(self, name)!r}: {why}")
        if self.model not in MODELS:
            bad("model", f"valid: {', '.join(MODELS)}")
        if self.mode not in MODES:
            bad("mode", f"valid: {', '.join(MODES)}")
        if not isinstance(self.select_batch, int) or self.select_batch < 0:
            bad("select_batch", "must be a non-negative integer (0: select on the training batches)")
        for name in ("batch", "points", "checkpoint_every", "eval_repeats", "select_every"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < (2 if name == "points" else 1):
                bad(name, "must be a positive integer (points >= 2)")
        if not isinstance(self.steps, int) or self.steps < 0 or self.seed < 0:
            bad("steps" if self.seed >= 0 else "seed", "must be a non-negative integer")
        if not (self.noise >= 0 and self.ctrl_noise >= 0 and all(s >= 0 for s in self.eval_noise)):
            bad("noise", "noise scales must be >= 0")
        valid_modules = ("readout",) if self.model == "esn" else TRAIN_MODULES  # the ESN has no f_θ
        bad_modules = [m for m in self.train_modules if m not in valid_modules]
        if bad_modules:  # here, before any run directory is written
            bad("train_modules", f"{bad_modules[0]!r} is not one of {', '.join(valid_modules)} for model {self.model!r}")
        if self.time_budget is not None and not self.time_budget > 0:
            bad("time_budget", "must be > 0 seconds")
        if self.lr_end is not None and not 0 < self.lr_end <= self.lr_peak:
            bad("lr_end", f"must be in (0, lr_peak={self.lr_peak!r}]")
        if not (self.clip_norm > 0 and self.lr_peak > 0):
            bad("clip_norm" if not self.clip_norm > 0 else "lr_peak", "must be > 0")

    @property
    def lr_floor(self) -> float:
        """The learning rate the cosine decays to."""
        return self.lr_peak / 10 if self.lr_end is None else self.lr_end

    @property
    def eval_len(self) -> int:
        return self.eval_points or self.points

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimConfig:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def default_config(**overrides) -> SimConfig:
    """The CPU smoke configuration (a few minutes here), with ``overrides`` applied."""
    return dataclasses.replace(SimConfig(), **overrides)


def gpu_config(**overrides) -> SimConfig:
    """The H100 study: whole drawings, 64 arms, 40 end-to-end steps, eval at 5 noise levels."""
    base = SimConfig(batch=64, points=1000, steps=40, warmup_steps=4, checkpoint_every=20,
                     eval_noise=(0.0, 0.005, 0.01, 0.02, 0.05), eval_repeats=4)
    return dataclasses.replace(base, **overrides)


def build_writer(model_xml: str | None = None, **writer_overrides):
    """The writer: from a stripped standalone XML if given, else Menagerie (cached)."""
    from esl_mjx.sim import writer

    wcfg = writer.default_config(**writer_overrides)
    if model_xml is None:
        return writer.get_writer(wcfg)
    import mujoco

    try:
        mj = mujoco.MjModel.from_xml_path(str(model_xml))
    except (ValueError, OSError) as e:
        raise InvalidConfigError(f"cannot load --model-xml {str(model_xml)!r}: {e}") from None
    return writer.Writer(wcfg, mj_model=mj)
