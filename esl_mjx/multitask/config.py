"""The configuration of one multi-task run: which shapes, which model, the conditioner's sizes.

Reservoir, optimiser and ensembling values come from the single-task
:class:`~esl_mjx.learn.config.RunConfig` (``run_config()`` builds it), whose defaults are the
paper's multi-task table (App. C: 5000 nodes, p 0.01, inputs ±0.1, dynamics ±0.5, S 0.2,
α 0.25) and training table (AdamW wd 1e-4, clip 1.0, 1e-7 → 1e-3 → 1e-5, 10 / 2000 steps).

>>> c = MultiTaskConfig(model="esl", shapes=("S", "c"))
>>> c.shapes
('Sshape', 'CShape')
>>> MultiTaskConfig.from_dict(c.to_dict()) == c
True
"""

from __future__ import annotations

import dataclasses
from typing import Any

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError, UnknownShapeError
from esl_mjx.learn.config import MODELS, RunConfig, config_from_dict

__all__ = ["SHAPE_SETS", "MultiTaskConfig", "resolve_shapes"]

SHAPE_SETS: dict[str, tuple[str, ...]] = {"paper": lasa.PAPER_SHAPES, "all": lasa.SHAPES}


def resolve_shapes(spec: str | tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """``"paper"``, ``"all"``, ``"S,C,L"`` or a sequence of names -> dataset names, in order."""
    if isinstance(spec, str):
        if spec in SHAPE_SETS:
            return SHAPE_SETS[spec]
        spec = [s for s in spec.split(",") if s.strip()]
        if not spec:
            raise UnknownShapeError(f"empty shape list; valid: {', '.join(SHAPE_SETS)} or names")
    names = tuple(lasa.resolve_name(s.strip()) for s in spec)
    if len(set(names)) != len(names):
        raise InvalidConfigError(f"shape list repeats a shape: {names}")
    return names


@dataclasses.dataclass(frozen=True)
class MultiTaskConfig:
    """Every knob of one multi-task run (see the module docstring for the defaults' source)."""

    model: str = "esl"
    shapes: tuple[str, ...] = lasa.PAPER_SHAPES
    seed: int = 0
    steps: int = 2010
    # Conditioner (Fig. 1): token width, attention heads and blocks, ResNet stage widths.
    d_model: int = 64
    heads: int = 4
    depth: int = 2
    widths: tuple[int, ...] = (16, 32, 64)
    image_size: int = 64
    # Readout hidden width and training tricks, as in the single-task RunConfig.
    hidden: int = 48
    feedback: str = "teacher"
    input_noise: float = 0.0
    ridge: float = 1e-6
    demos_per_step: int = 1  # demos of every shape per training step (7: the full batch)
    # Training data and ESL readout as in the single-task RunConfig (docs/results.md): stride 48,
    # 21 windows, no noise on window 0; readout "linear+mlp" (+ the conditioner's output layer
    # zero-initialised) and warm_start (ridge fit of the linear path before BPTT).
    window_stride: int = 49
    n_windows: int = 0
    noise_from_window: int = 0
    readout: str = "mlp"
    warm_start: bool = False
    zero_conditioner: bool = True  # readout "linear+mlp": zero the conditioner's output layer at init
    # Leave-one-demo-out: also train on demos 0-5 of every shape and draw the 7th.
    heldout: bool = True
    noise_scales: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 4.0)
    noise_repeats: int = 3
    latency_repeats: int = 20
    checkpoint_every: int = 500
    overrides: tuple[tuple[str, Any], ...] = ()  # other RunConfig fields, e.g. (("leak", 0.3),)

    def __post_init__(self):
        object.__setattr__(self, "shapes", resolve_shapes(self.shapes))
        object.__setattr__(self, "widths", tuple(self.widths))
        object.__setattr__(self, "overrides", tuple(tuple(kv) for kv in self.overrides))
        object.__setattr__(self, "noise_scales", tuple(self.noise_scales))
        if self.model not in MODELS:
            raise InvalidConfigError(f"model={self.model!r}: unknown model; valid: {', '.join(MODELS)}")
        for name in ("d_model", "heads", "image_size", "latency_repeats", "demos_per_step"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise InvalidConfigError(f"{name}={getattr(self, name)!r}: must be an integer >= 1")
        if self.d_model % self.heads:
            raise InvalidConfigError(f"d_model={self.d_model} must be a multiple of heads={self.heads}")
        rc = self.run_config()  # validates seed, steps, feedback, overrides
        if self.model in ("esl", "esn"):  # reservoir values: refused (alpha) or warned (S >= 1) here, as build_reservoir does
            from esl_mjx.models.reservoir import check_hyperparameters

            check_hyperparameters(rc.n_nodes, rc.connectivity, rc.leak, rc.spectral_radius, rc.input_scale)

    def run_config(self) -> RunConfig:
        """The single-task config carrying this run's shared values (reservoir, optimiser ...)."""
        try:
            base = dict(model=self.model, shape=self.shapes[0], seed=self.seed, steps=self.steps,
                        hidden=self.hidden, feedback=self.feedback, input_noise=self.input_noise,
                        ridge=self.ridge, checkpoint_every=self.checkpoint_every,
                        window_stride=self.window_stride, n_windows=self.n_windows,
                        noise_from_window=self.noise_from_window, readout=self.readout, warm_start=self.warm_start)
            if self.steps < 2010:  # a shorter run keeps the schedule's shape: decay over what is left
                base["decay_steps"] = max(1, self.steps - 10)
            return RunConfig(**{**base, **dict(self.overrides)})
        except TypeError as e:
            raise InvalidConfigError(f"overrides={self.overrides!r}: {e}") from None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MultiTaskConfig:
        return config_from_dict(cls, d)
