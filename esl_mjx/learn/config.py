"""The configuration of one training run: a frozen dataclass, validated at construction.

Configs are code: ``train/configs/<model>.py::default_config()`` returns one of these,
and ``dataclasses.replace`` derives variants. ``to_dict``/``from_dict`` round-trip it
through the ``config.json`` of a run directory (used to refuse a workdir of another run).

>>> c = RunConfig(model="esl", shape="S")
>>> RunConfig.from_dict(c.to_dict()) == c
True
"""

from __future__ import annotations

import dataclasses
from typing import Any

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.protocol import check_protocol

__all__ = ["MODELS", "FEEDBACK", "OBJECTIVES", "INNER_LOSSES", "BPTT_SELECTIONS", "NOISE_COPIES", "RunConfig", "config_from_dict"]

MODELS: tuple[str, ...] = ("esl", "esn", "ff", "ff_ens")
FEEDBACK: tuple[str, ...] = ("teacher", "closed", "rollout")
OBJECTIVES: tuple[str, ...] = ("demos", "inner_folds")
INNER_LOSSES: tuple[str, ...] = ("chunks", "soft_dtw")  # esl_mjx.learn.inner_folds
BPTT_SELECTIONS: tuple[str, ...] = ("final", "inner_demo")  # esl_mjx.learn.step_selection
# Noisy copies of every window in a ridge fit with input_noise (ESN readout, ESL warm start, inner folds).
NOISE_COPIES = 8


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Every knob of one run; defaults are the paper's (App. C) unless stated."""

    model: str = "esl"
    shape: str = "Sshape"
    seed: int = 0
    # Reservoir (ESL, ESN): App. C tables; spectral_radius, leak, input_scale from the grid search.
    n_nodes: int = 5000
    connectivity: float = 0.01
    weight_range: tuple[float, float] = (-0.5, 0.5)
    spectral_radius: float = 0.2
    leak: float = 0.25
    input_scale: float = 0.1
    topology: str = "bernoulli"  # the paper's Bernoulli(p) adjacency; "fixed": k permutations
    # Learnable layers (ESL, FF): hidden 48 puts the ESL at the ESN's parameter count (~0.48 M).
    hidden: int = 48
    # Optimiser (App. C): AdamW, clip 1.0, warmup-cosine 1e-7 -> 1e-3 -> 1e-5.
    steps: int = 2010
    weight_decay: float = 1e-4
    clip_norm: float = 1.0
    lr_init: float = 1e-7
    lr_peak: float = 1e-3
    lr_end: float = 1e-5
    warmup_steps: int = 10
    decay_steps: int = 2000
    # Training tricks (not in the paper; see docs/results/esl_recipe.md).
    # "teacher": demo inputs (Alg. 1); "closed": own last predicted point, gradient stopped there;
    # "rollout": own last predicted point with the gradient through it (BPTT over the whole drawing)
    feedback: str = "teacher"
    # Per-module learning rates: ((dotted path prefix, factor), ...), e.g. (("readout.linear", 0.0),) freezes
    # the ridge-fitted linear path while f_θ and the MLP branch train; the longest matching prefix wins.
    module_lr: tuple[tuple[str, float], ...] = ()
    start_noise: float = 0.0  # std (model units) of a random displacement of each training drawing's start
    input_noise: float = 0.0  # std (model units) of Gaussian noise on the training inputs
    mixup: bool = False  # also train on random convex combinations of pairs of training demos
    # Also train on every training demo moved onto every other's start, the move fading out toward the
    # goal (esl_mjx.data.transplant): D demos become D²; inner folds transplant only their own demos.
    start_transplants: bool = False
    # What BPTT descends: "demos", the loss of Alg. 1 on the training demos' windows; "inner_folds",
    # each training demo drawn closed loop by the ridge readout of the others, only f_θ trained
    # (variable projection, esl_mjx.learn.inner_folds; needs the ESL's warm start).
    objective: str = "demos"
    # How each inner-fold drawing is scored (objective="inner_folds" only): "chunks", the squared error of the
    # i-th drawn against the i-th demo point; "soft_dtw", the soft-DTW divergence of the two paths (timing
    # not charged, as by the Fréchet distance), smoothing soft_dtw_gamma in model units².
    inner_loss: str = "chunks"
    soft_dtw_gamma: float = 1e-3
    # Which BPTT step's f_θ is kept (esl_mjx.learn.step_selection): "final", the last; "inner_demo", the
    # best (step 0 included) every checkpoint_every steps by the closed-loop Fréchet of the last training
    # demo, which the objective then leaves out (objective="inner_folds" only).
    bptt_selection: str = "final"
    noise_from_window: int = 0  # windows before this one get no input noise (1: the exact start point)
    # Training windows: the paper's are non-overlapping (stride 49, 20 per demo). stride 48 makes a
    # window's last target the next window's input (what the closed loop feeds back); n_windows
    # pads the demos with their final point to that many windows (21 = the closed loop's queries).
    window_stride: int = 49
    n_windows: int = 0  # 0: as many as fit
    # ESL readout g_θ (not in the paper; docs/results/esl_recipe.md): "mlp" is the paper's N -> hidden -> chunk MLP;
    # "linear+mlp" adds a linear path W_lin x + b from the full state and zero-initialises the last
    # layers of the MLP and of f_θ, so the fresh ESL computes its reservoir's ESN. warm_start fits
    # W_lin, b by the ESN's ridge regression (``ridge``, same noisy copies) before BPTT.
    readout: str = "mlp"
    warm_start: bool = False
    warm_ridges: tuple[float, ...] = ()  # non-empty: λ (ESN, ESL warm start) is the one of these that draws best
    # ... "best" = lowest closed-loop Fréchet averaged over these feedback-noise scales (LASA units; one
    # noisy drawing per demo each): (0.0,) scores the clean drawing only, (0.0, 1.0) also its robustness
    warm_score_noise: tuple[float, ...] = (0.0,)
    # How λ is chosen among warm_ridges (ESN readout and ESL warm start; esl_mjx.learn.ridge_selection):
    # "inner_folds" leave-one-out inside the training demos; "training_demos" on the fitted demos themselves.
    ridge_selection: str = "training_demos"
    # ESN readout (and the ESL's warm start).
    ridge: float = 1e-6
    washout: int = 0
    # FF + temporal ensembling (ACT): weights exp(-m i), query every `period` points.
    ens_m: float = 0.01
    ens_period: int = 24
    # Protocol (esl_mjx.learn.protocol): "train" scores the 7 training demos (the paper's); "heldout"
    # trains on 6 and scores demo ``fold`` (None: every fold in turn, their mean).
    protocol: str = "train"
    fold: int | None = None
    # Evaluation.
    start_radii: tuple[float, ...] = (2.0, 5.0)  # start-perturbation circles (LASA units), start_angles on each
    start_angles: int = 8
    convergence_tol: float = 1.0  # LASA units: "reached the end point" (drawings continued to twice the demo)
    noise_scales: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 4.0)
    noise_repeats: int = 3
    latency_repeats: int = 50
    checkpoint_every: int = 500
    searched: str = ""  # where the reservoir values came from (grid search record)

    def __post_init__(self):
        def bad(name, why):
            raise InvalidConfigError(f"{name}={getattr(self, name)!r}: {why}")
        if self.model not in MODELS:
            bad("model", f"unknown model; valid: {', '.join(MODELS)}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            bad("seed", "must be a non-negative integer")
        if not isinstance(self.steps, int) or self.steps < 0:
            bad("steps", "must be a non-negative integer")
        if self.feedback not in FEEDBACK:
            bad("feedback", f"must be one of {', '.join(FEEDBACK)}")
        if self.hidden < 1:
            bad("hidden", "must be >= 1")
        if not 1 <= self.ens_period <= 48:
            bad("ens_period", "must be in [1, 48]")
        object.__setattr__(self, "module_lr", tuple(tuple(m) for m in self.module_lr))
        if any(len(m) != 2 or not isinstance(m[0], str) or not m[1] >= 0 for m in self.module_lr):
            bad("module_lr", "must be (path prefix, factor >= 0) pairs")
        if not self.start_noise >= 0:
            bad("start_noise", "must be >= 0")
        if self.input_noise < 0 or self.ridge < 0 or self.washout < 0:
            bad("input_noise" if self.input_noise < 0 else "ridge" if self.ridge < 0 else "washout", "must be >= 0")
        if not 1 <= self.window_stride <= 49:
            bad("window_stride", "must be in [1, 49]")
        if self.n_windows < 0 or self.noise_from_window < 0:
            bad("n_windows" if self.n_windows < 0 else "noise_from_window", "must be >= 0")
        if self.readout not in ("mlp", "linear+mlp"):
            bad("readout", "must be 'mlp' or 'linear+mlp'")
        if self.objective not in OBJECTIVES:
            bad("objective", f"must be one of {', '.join(OBJECTIVES)}")
        if self.objective == "inner_folds" and not self.warm_start:
            bad("objective", "'inner_folds' needs warm_start=True (model='esl', readout='linear+mlp')")
        if self.inner_loss not in INNER_LOSSES:
            bad("inner_loss", f"must be one of {', '.join(INNER_LOSSES)}")
        if self.inner_loss != "chunks" and self.objective != "inner_folds":
            bad("inner_loss", "applies to objective='inner_folds' only")
        if not self.soft_dtw_gamma > 0:
            bad("soft_dtw_gamma", "must be > 0")
        if self.start_transplants and self.objective == "inner_folds":  # a transplant of the left-out demo is that demo's shape
            bad("start_transplants", "does not combine with objective='inner_folds'")
        if self.bptt_selection not in BPTT_SELECTIONS:
            bad("bptt_selection", f"must be one of {', '.join(BPTT_SELECTIONS)}")
        if self.bptt_selection == "inner_demo" and self.objective != "inner_folds":
            bad("bptt_selection", "'inner_demo' needs objective='inner_folds'")
        if self.warm_start and (self.model != "esl" or self.readout != "linear+mlp"):
            bad("warm_start", "needs model='esl' and readout='linear+mlp'")
        if self.ridge_selection not in ("training_demos", "inner_folds"):
            bad("ridge_selection", "must be 'training_demos' or 'inner_folds'")
        if any(r < 0 for r in self.warm_ridges):
            bad("warm_ridges", "must be >= 0")
        if not self.warm_score_noise or any(not v >= 0 for v in self.warm_score_noise):
            bad("warm_score_noise", "needs one or more scales >= 0")
        if self.topology not in ("bernoulli", "fixed"):
            bad("topology", "must be 'bernoulli' or 'fixed'")
        if self.checkpoint_every < 1:
            bad("checkpoint_every", "must be >= 1")
        check_protocol(self.protocol, self.fold)
        if self.start_angles < 1 or any(not r > 0 for r in self.start_radii) or not self.convergence_tol > 0:
            bad("start_angles" if self.start_angles < 1 else "convergence_tol" if not self.convergence_tol > 0
                else "start_radii", "must be > 0")
        if self.model in ("esl", "esn"):  # the same checks (and S >= 1 warning) as build_reservoir, before any compute
            from esl_mjx.models.reservoir import check_hyperparameters

            check_hyperparameters(self.n_nodes, self.connectivity, self.leak, self.spectral_radius, self.input_scale)

    def windows(self, pos):
        """The training windows of normalised demos ``pos`` (D, T, 2) under this config (with
        ``start_transplants``, of the D² demos :func:`~esl_mjx.data.transplant.transplant_starts` makes)."""
        from esl_mjx.data.transplant import transplant_starts
        from esl_mjx.data.windows import WINDOW, make_windows
        if self.start_transplants:
            pos = transplant_starts(pos)
        return make_windows(pos, WINDOW, stride=self.window_stride, n_windows=self.n_windows or None)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        # run directories written before "bernoulli" became the default hold no topology
        return config_from_dict(cls, {"topology": "fixed", **d})


def config_from_dict(cls, d: dict[str, Any]):
    """``cls(**d)`` of a frozen config dataclass read back from JSON: unknown keys are refused
    (typed error naming them) and JSON lists become the tuples the dataclass holds."""
    unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise InvalidConfigError(f"unknown config keys {sorted(unknown)}")
    return cls(**{k: _tuples(v) for k, v in d.items()})


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v
