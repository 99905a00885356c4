"""The configuration of one multi-task run: the shapes, the single-task run values, the conditioner.

A :class:`MultiTaskConfig` holds a single-task :class:`~esl_mjx.learn.config.RunConfig` as
``run`` (model, seed, reservoir, optimiser, training data, readout, evaluation values; its
``shape`` is unused: the shapes are ``shapes``), and adds only what is multi-task: the shape
list, the conditioner's sizes (Fig. 1), the demos per step, the legacy held-out model and whether the
conditioner's output starts at zero. ``run.protocol`` / ``run.fold`` pick the demos trained on
and scored (:mod:`esl_mjx.learn.protocol`). ``RunConfig``'s defaults are the paper's multi-task
table (App. C: 5000 nodes, p 0.01, inputs ±0.1, dynamics ±0.5, S 0.2, α 0.25) and training
table (AdamW wd 1e-4, clip 1.0, 1e-7 → 1e-3 → 1e-5, 10 / 2000 steps). The runs' defaults are
code: ``train/configs/multitask.py``.

>>> from esl_mjx.learn.config import OptimiserConfig
>>> c = MultiTaskConfig(shapes=("S", "c"), run=RunConfig(model="ff", optimiser=OptimiserConfig(steps=30)))
>>> c.shapes, c.run.model
(('Sshape', 'CShape'), 'ff')
>>> MultiTaskConfig.from_dict(c.to_dict()) == c
True
"""

from __future__ import annotations

import dataclasses
from typing import Any

from esl_mjx.data import lasa
from esl_mjx.data.lasa import SHAPE_SETS, resolve_shapes
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import ReservoirConfig, RunConfig, config_from_dict
from esl_mjx.learn.protocol import N_DEMOS

__all__ = ["SHAPE_SETS", "MultiTaskConfig", "resolve_shapes"]

@dataclasses.dataclass(frozen=True)
class MultiTaskConfig:
    """One multi-task run: ``run`` (the single-task values) plus the multi-task ones below."""

    shapes: tuple[str, ...] = lasa.PAPER_SHAPES
    run: RunConfig = dataclasses.field(default_factory=RunConfig)
    # Conditioner (Fig. 1): token width, attention heads and blocks, ResNet stage widths, image side.
    d_model: int = 64
    heads: int = 4
    depth: int = 2
    widths: tuple[int, ...] = (16, 32, 64)
    image_size: int = 64
    demos_per_step: int = 1  # demos of every shape per training step (7: the full batch)
    zero_conditioner: bool = True  # ESL readout "linear+mlp": zero the conditioner's output layer at init
    # run.protocol "train" only: also train on demos 0-5 of every shape and draw demo 6 (the legacy held-out
    # model, kept as it was: its character images show all 7 demos, so it is no clean fold; run.protocol
    # "heldout" is the clean one). Off by default: it doubles a run's time for a number no table uses
    heldout: bool = False
    # BPTT recipe chosen on an inner validation demo (esl_mjx/multitask/recipe_selection.py): peak rates tried
    # (the run's whole schedule scaled to each), scored every ``val_every`` steps up to ``run.optimiser.steps``;
    # empty: run.optimiser.lr_peak and .steps as they are
    bptt_lrs: tuple[float, ...] = ()
    val_every: int = 50
    val_demos: int = 1  # the last this many training demos validate in turn; a recipe scores their mean
    # Reservoir values (spectral radius, leak, input scale) chosen with λ by inner leave-one-demo-out
    # (esl_mjx/multitask/reservoir_selection.py) for the models fitted by ridge (the ESN, the ESL's warm
    # start); empty: ``run``'s values as they are
    reservoir_grid: tuple[tuple[float, float, float], ...] = ()
    # ESL with a frozen linear path: every ``refit_every`` BPTT steps (in the recipe's fine-tunes and the run's)
    # the linear path is refitted by ridge, at the run's λ, on the states the trained conditioner now drives
    # (esl_mjx.multitask.training.refit_linear); 0: never (the path stays the warm start's)
    refit_every: int = 0

    def __post_init__(self):
        object.__setattr__(self, "shapes", resolve_shapes(self.shapes))
        object.__setattr__(self, "widths", tuple(self.widths))
        object.__setattr__(self, "bptt_lrs", tuple(self.bptt_lrs))
        object.__setattr__(self, "reservoir_grid", _reservoir_grid(self.reservoir_grid))
        if not isinstance(self.run, RunConfig):
            raise InvalidConfigError(f"run={self.run!r}: must be a RunConfig")
        if any(not lr > 0 for lr in self.bptt_lrs) or (self.bptt_lrs and self.run.model == "esn"):
            raise InvalidConfigError(f"bptt_lrs={self.bptt_lrs!r}: rates > 0, for a model trained by gradient steps")
        for name in ("d_model", "heads", "image_size", "demos_per_step", "val_every", "val_demos"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise InvalidConfigError(f"{name}={value!r}: must be an integer >= 1")
        n_train = N_DEMOS - (self.run.protocol == "heldout")
        if self.bptt_lrs and self.val_demos >= n_train:
            raise InvalidConfigError(f"val_demos={self.val_demos}: the recipe's validation demos must leave some of "
                                     f"the {n_train} training demos ({self.run.protocol} protocol) to train on")
        if not isinstance(self.refit_every, int) or isinstance(self.refit_every, bool) or self.refit_every < 0:
            raise InvalidConfigError(f"refit_every={self.refit_every!r}: must be an integer >= 0")
        if self.refit_every and not (self.run.readout.warm_start and self.run.model == "esl"):
            raise InvalidConfigError(f"refit_every={self.refit_every}: refits the linear path of a warm-started ESL "
                                     f"(run.model={self.run.model!r}, "
                                     f"run.readout.warm_start={self.run.readout.warm_start})")
        if self.run.data.start_transplants:  # the windows of every shape are made in one batch: transplants mix shapes
            raise InvalidConfigError("run.data.start_transplants=True: single-task only")
        if self.run.evaluation.latency_repeats < 1:
            raise InvalidConfigError(f"run.evaluation.latency_repeats={self.run.evaluation.latency_repeats!r}: "
                                     "must be >= 1")
        if self.d_model % self.heads:
            raise InvalidConfigError(f"d_model={self.d_model} must be a multiple of heads={self.heads}")
        ridge = self.run.readout
        if self.reservoir_grid and not (len(ridge.warm_ridges) > 1 and ridge.ridge_selection == "inner_folds"):
            raise InvalidConfigError(f"reservoir_grid={self.reservoir_grid!r}: is chosen with λ by inner folds, so it "
                                     "needs run.readout.warm_ridges (several) and "
                                     "run.readout.ridge_selection='inner_folds'")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # ``run`` nested as its own dict

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MultiTaskConfig:
        """The config of a ``config.json``; unknown keys (here or in ``run``) are refused. A file of
        the flat layout written before ``run`` was nested is read as the run it described."""
        if "run" not in d:
            d = _from_flat(d)
        d = {"heldout": True, **d}  # written before the field existed: those runs trained the legacy model
        run = d["run"] if isinstance(d["run"], RunConfig) else RunConfig.from_dict(d["run"])
        return config_from_dict(cls, {**d, "run": run})


def _reservoir_grid(grid) -> tuple[tuple[float, float, float], ...]:
    """``grid`` as a tuple of ``(spectral_radius, leak, input_scale)`` triples (a JSON file's lists
    included); each within a run's own reservoir bounds (:func:`~esl_mjx.models.reservoir.check_reservoir_values`),
    no triple twice."""
    from esl_mjx.models.reservoir import check_reservoir_values  # lazy: this module imports without jax

    try:
        out = tuple((float(s), float(a), float(k)) for s, a, k in grid)
    except (TypeError, ValueError):
        raise InvalidConfigError(f"reservoir_grid={grid!r}: must be (spectral_radius, leak, input_scale) triples")
    for s, a, k in out:
        try:
            check_reservoir_values(a, s, k, stacklevel=5)
        except InvalidConfigError as e:
            raise InvalidConfigError(f"reservoir_grid entry {(s, a, k)!r}: {e}") from None
    if len(set(out)) != len(out):
        raise InvalidConfigError(f"reservoir_grid={grid!r}: a triple given twice")
    return out


# The flat layout (before the run values were nested): these keys were RunConfig fields declared
# again here, ``overrides`` held any other RunConfig field, and the schedule decayed over what a
# shorter run had left. Kept so that older run directories resume.
_FLAT_RUN_KEYS = ("model", "seed", "steps", "hidden", "feedback", "input_noise", "ridge", "window_stride",
                  "n_windows", "noise_from_window", "readout", "warm_start", "noise_scales", "noise_repeats",
                  "latency_repeats", "checkpoint_every")
_FLAT_DEFAULTS = dict(model="esl", seed=0, steps=2010, latency_repeats=20)


def _from_flat(d: dict[str, Any]) -> dict[str, Any]:
    """A flat-layout config dict -> the nested one, with the same effective run values."""
    d = dict(d)
    run = {**_FLAT_DEFAULTS, **{k: d.pop(k) for k in _FLAT_RUN_KEYS if k in d}}
    run["shape"] = resolve_shapes(d.get("shapes", lasa.PAPER_SHAPES))[0]
    if run["steps"] < 2010:
        run["decay_steps"] = max(1, run["steps"] - 10)
    overrides = dict(tuple(kv) for kv in d.pop("overrides", ()))  # an unknown name is refused by from_dict
    return {**d, "run": RunConfig.from_dict({"topology": ReservoirConfig.topology, **run, **overrides})}
