"""The configuration of one sim run (``train.sim``): the arm's knobs around the policy's own :class:`RunConfig`.

A :class:`SimConfig` composes the single-task config of the policy it trains (``run``: model,
shape, seed, reservoir, the kinematic LASA recipe) and adds what the arm needs: the batch of
arms, joint noise, the drawing length, the end-to-end optimiser (its own values: a fine-tune at a
low peak, not the LASA schedule), best-parameter selection, the evaluation on the arm. The
defaults (CPU smoke, GPU study) are configs as code in ``train/configs/sim.py``; ``to_dict`` /
``from_dict`` round-trip it through the ``config.json`` of a sim run directory, refusing
unknown keys like every config.

>>> from esl_mjx.learn.config import ReservoirConfig
>>> c = SimConfig(run=RunConfig(model="ff", hidden=4, reservoir=ReservoirConfig(n_nodes=8)), mode="kinematic")
>>> SimConfig.from_dict(c.to_dict()) == c, c.model, c.seed
(True, 'ff', 0)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import RunConfig, config_from_dict

__all__ = ["MODES", "TRAIN_MODULES", "SimConfig"]

MODES = ("kinematic", "end_to_end")
TRAIN_MODULES = ("embed", "readout")  # f_θ (input network) and g_θ (readout) of every learnable model


def _sigma(v) -> bool:
    """Whether ``v`` is a usable noise scale (rad): a finite number >= 0."""
    try:
        return math.isfinite(float(v)) and float(v) >= 0
    except (TypeError, ValueError):
        return False


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Every knob of one ``train.sim`` run; the policy's own config is ``run``."""

    mode: str = "end_to_end"
    batch: int = 4  # arms per step (demo i % 7, each its own noise key)
    noise: float = 0.01  # rad, joint-position noise during training (the writer's qpos_noise)
    ctrl_noise: float = 0.0  # rad, actuator-target noise
    points: int = 97  # pen points compared per drawing (1000: the whole demo)
    # end_to_end: each arm draws a random ``points``-long segment of its demo (starting at a policy query,
    # the reservoir burned in on the demo before it): truncated BPTT over the whole drawing.
    segments: bool = False
    steps: int = 3  # end-to-end gradient steps (the kinematic LASA steps: run.optimiser.steps)
    # End-to-end optimiser: the paper's recipe (AdamW, clip 1.0), warmup-cosine at a fine-tuning peak.
    lr_peak: float = 1e-4
    lr_end: float | None = None  # None: lr_peak / 10 (a fixed floor above a low peak would decay upwards)
    warmup_steps: int = 2
    weight_decay: float = 1e-4
    clip_norm: float = 1.0
    # end_to_end: the top-level modules fine-tuned (() = all). ("embed",) trains the input network f_θ
    # alone: its fan-in is 48, so it tolerates a learning rate far above the 5000-wide readout's.
    train_modules: tuple[str, ...] = ()
    # end_to_end: per-module rates, "module=factor" (module's rate = factor x the schedule; others 1):
    # ("readout=0.1",) trains g_θ at a tenth of f_θ's rate.
    lr_scale: tuple[str, ...] = ()
    remat: bool = True  # jax.checkpoint per policy query
    time_budget: float | None = None  # end_to_end: seconds of steps (after the first) before stopping early
    deadline: float | None = None  # end_to_end: Unix time after which no further step starts
    select_best: bool = True  # end_to_end: evaluate the parameters of the best training score (step 0 included)
    # Selection score of a step: its masked loss + diverged_penalty x the fraction of arms that diverged
    # (the masked loss alone would prefer parameters whose hard arms diverge and drop out of it).
    diverged_penalty: float = 1.0
    # select_batch > 0: score candidates every select_every steps on one fixed batch of that many arms
    # (its own noise keys and segments), not on each step's training batch, whose loss varies more
    # between batches than between parameters (docs/results/sim.md).
    select_batch: int = 0
    select_every: int = 5
    checkpoint_every: int = 10  # end-to-end steps (the LASA training checkpoints every run.checkpoint_every)
    # Evaluation on the arm after training.
    eval_noise: tuple[float, ...] = (0.0, 0.01)
    eval_repeats: int = 1  # noise samples per demo
    eval_points: int | None = None  # None: same as ``points``
    # The writer's speed knobs (WriterConfig.ik_iterations, .timestep), for train.sim's writer (its own
    # scores on the arm included; eval.sim keeps the reference writer). The defaults are the reference;
    # ik_iterations=1 moves the pen by <= 1.5 µm on the S demos, timestep=0.005 (2 substeps) by <= 0.12 mm
    # (``python -m bench.sim_throughput --accuracy``; tests/test_writer_fast_settings.py).
    ik_iterations: int = 2
    timestep: float = 0.002  # s per physics step: 0.01 s / timestep substeps per control step
    init_run: str | None = None  # run directory of the policy to fine-tune (end_to_end)
    model_xml: str | None = None  # stripped standalone writer XML (no Menagerie)
    run: RunConfig = dataclasses.field(default_factory=RunConfig)  # the policy: model, shape, seed, LASA recipe

    def __post_init__(self):
        def bad(name, why):
            raise InvalidConfigError(f"SimConfig.{name}={getattr(self, name)!r}: {why}")
        if not isinstance(self.run, RunConfig):
            bad("run", "must be a RunConfig")
        if self.mode not in MODES:
            bad("mode", f"valid: {', '.join(MODES)}")
        if self.run.protocol == "heldout" and self.run.fold is None:  # one sim run holds one policy
            raise InvalidConfigError("SimConfig.run.fold=None: a held-out sim run needs a fold (the one demo it "
                                     "never trains on)")
        if not isinstance(self.select_batch, int) or self.select_batch < 0:
            bad("select_batch", "must be a non-negative integer (0: select on the training batches)")
        for name in ("batch", "points", "checkpoint_every", "eval_repeats", "select_every"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < (2 if name == "points" else 1):
                bad(name, "must be a positive integer (points >= 2)")
        if not isinstance(self.steps, int) or self.steps < 0:
            bad("steps", "must be a non-negative integer")
        for name in ("noise", "ctrl_noise"):  # inf >= 0 holds: finiteness is checked apart
            if not _sigma(getattr(self, name)):
                bad(name, "noise scales must be finite and >= 0")
        if not all(_sigma(s) for s in self.eval_noise):
            bad("eval_noise", "every evaluation noise σ must be finite and >= 0")
        if not isinstance(self.ik_iterations, int) or self.ik_iterations < 1:
            bad("ik_iterations", "must be a positive integer")
        n = 0.01 / self.timestep if _sigma(self.timestep) and self.timestep > 0 else 0.0
        if not (n >= 1 and abs(n - round(n)) < 1e-6):
            bad("timestep", "must divide the 0.01 s control step (0.002: 5 substeps, 0.005: 2)")
        if self.eval_points is not None and (not isinstance(self.eval_points, int) or self.eval_points < 2):
            bad("eval_points", "must be an integer >= 2 (or None: same as points)")
        valid_modules = ("readout",) if self.model == "esn" else TRAIN_MODULES  # the ESN has no f_θ
        bad_modules = [m for m in self.train_modules if m not in valid_modules]
        if bad_modules:  # here, before any run directory is written
            bad("train_modules", f"{bad_modules[0]!r} is not one of {', '.join(valid_modules)} for model {self.model!r}")
        try:
            scales = self.module_lr_scales
        except ValueError as e:
            bad("lr_scale", str(e))
        trained = self.train_modules or valid_modules
        for m, f in scales.items():
            if m not in trained:
                bad("lr_scale", f"{m!r} is not a trained module ({', '.join(trained)})")
            if not (math.isfinite(f) and f > 0):
                bad("lr_scale", f"the factor of {m!r} must be finite and > 0, got {f!r}")
        if self.time_budget is not None and not self.time_budget > 0:
            bad("time_budget", "must be > 0 seconds")
        if self.lr_end is not None and not 0 < self.lr_end <= self.lr_peak:
            bad("lr_end", f"must be in (0, lr_peak={self.lr_peak!r}]")
        if not (self.clip_norm > 0 and self.lr_peak > 0):
            bad("clip_norm" if not self.clip_norm > 0 else "lr_peak", "must be > 0")

    @property
    def model(self) -> str:
        return self.run.model

    @property
    def shape(self) -> str:
        return self.run.shape

    @property
    def seed(self) -> int:
        """The run's one seed: the policy's fixed parts and the arms' noise keys both derive from it."""
        return self.run.seed

    @property
    def module_lr_scales(self) -> dict[str, float]:
        """``lr_scale`` as ``{module: factor}`` (ValueError on an entry that is not ``name=number``)."""
        out = {}
        for entry in self.lr_scale:
            name, sep, factor = str(entry).partition("=")
            try:
                out[name.strip()] = float(factor)
            except ValueError:
                sep = ""
            if not sep or not name.strip():
                raise ValueError(f"{entry!r} is not module=factor")
        return out

    @property
    def lr_floor(self) -> float:
        """The learning rate the cosine decays to."""
        return self.lr_peak / 10 if self.lr_end is None else self.lr_end

    @property
    def eval_len(self) -> int:
        return self.eval_points or self.points

    @property
    def writer_overrides(self) -> dict[str, Any]:
        """The :class:`~esl_mjx.sim.writer.WriterConfig` fields this run trains with (``build_writer(**...)``)."""
        return dict(ik_iterations=self.ik_iterations, timestep=self.timestep)

    def check_drawing(self, length: int) -> None:
        """Refuses drawings longer than the demo (``length`` points): before any run folder is written,
        where ``make_batch`` and the evaluation would otherwise fail mid-run.

        >>> SimConfig(points=1001).check_drawing(1000)
        Traceback (most recent call last):
        ...
        esl_mjx.errors.InvalidConfigError: SimConfig.points=1001: longer than the 1000-point demos of 'Sshape'
        """
        for name in ("points", "eval_points"):
            if (getattr(self, name) or 0) > length:
                raise InvalidConfigError(f"SimConfig.{name}={getattr(self, name)!r}: longer than the "
                                         f"{length}-point demos of {self.shape!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimConfig:
        if isinstance(d.get("run"), dict):
            d = {**d, "run": RunConfig.from_dict(d["run"])}
        return config_from_dict(cls, d)
