"""The configuration of one training run: a frozen dataclass of frozen parts, validated at construction.

A :class:`RunConfig` names the run (model, shape, seed, protocol and fold, the learnable layers'
sizes) and holds its values in parts, one per concern: ``reservoir`` (:class:`ReservoirConfig`),
``optimiser`` (:class:`OptimiserConfig`), ``bptt`` (what the gradient steps descend,
:class:`BpttConfig`), ``data`` (the training windows and their augmentations, :class:`DataConfig`),
``readout`` (the ESL's readout and the ridge fits, :class:`ReadoutConfig`) and ``evaluation``
(:class:`EvaluationConfig`).

Configs are code: ``train/configs/<model>.py::default_config()`` returns one of these, and
``dataclasses.replace`` derives variants, part by part
(``replace(cfg, optimiser=replace(cfg.optimiser, steps=0))``). ``to_dict``/``from_dict`` round-trip
it through the ``config.json`` of a run directory (used to refuse a workdir of another run);
``from_dict`` also reads the flat layout of the run directories written before the parts
(:data:`FLAT_KEYS`: each old key's part and name).

>>> c = RunConfig(model="esl", shape="S", reservoir=ReservoirConfig(n_nodes=64))
>>> RunConfig.from_dict(c.to_dict()) == c, c.reservoir.n_nodes, c.optimiser.steps
(True, 64, 2010)
>>> old = RunConfig.from_dict({"model": "esl", "n_nodes": 64, "readout": "linear+mlp", "bptt_selection": "final"})
>>> old.reservoir.n_nodes, old.readout.kind, old.bptt.selection
(64, 'linear+mlp', 'final')
>>> RunConfig.from_dict({"reservoir": {"nodes": 64}})
Traceback (most recent call last):
...
esl_mjx.errors.InvalidConfigError: unknown config keys ['reservoir.nodes']
"""

from __future__ import annotations

import dataclasses
from typing import Any

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.protocol import check_protocol

__all__ = ["MODELS", "FEEDBACK", "OBJECTIVES", "INNER_LOSSES", "BPTT_SELECTIONS", "NOISE_COPIES", "ReservoirConfig",
           "OptimiserConfig", "BpttConfig", "DataConfig", "ReadoutConfig", "EvaluationConfig", "RunConfig", "PARTS",
           "FLAT_KEYS", "config_from_dict"]

MODELS: tuple[str, ...] = ("esl", "esn", "ff", "ff_ens")
FEEDBACK: tuple[str, ...] = ("teacher", "closed", "rollout")
OBJECTIVES: tuple[str, ...] = ("demos", "inner_folds")
INNER_LOSSES: tuple[str, ...] = ("chunks", "soft_dtw")  # esl_mjx.learn.inner_folds
BPTT_SELECTIONS: tuple[str, ...] = ("final", "inner_demo")  # esl_mjx.learn.step_selection
# Noisy copies of every window in a ridge fit with input_noise (ESN readout, ESL warm start, inner folds).
NOISE_COPIES = 8


def _bad(owner, name, why):
    raise InvalidConfigError(f"{name}={getattr(owner, name)!r}: {why}")


@dataclasses.dataclass(frozen=True)
class ReservoirConfig:
    """The fixed reservoir (ESL, ESN): App. C tables; spectral_radius, leak, input_scale from the grid search.
    Its bounds are checked by :class:`RunConfig` for the models that build one."""

    n_nodes: int = 5000
    connectivity: float = 0.01
    weight_range: tuple[float, float] = (-0.5, 0.5)
    spectral_radius: float = 0.2
    leak: float = 0.25
    input_scale: float = 0.1
    topology: str = "bernoulli"  # the paper's Bernoulli(p) adjacency; "fixed": k permutations
    searched: str = ""  # where the reservoir values came from (grid search record)
    # >0: the ELL layouts padded to at least this width (the same matrix), so runs of several seeds share
    # their compiled programs (esl_mjx.models.reservoir.ell_width); 0: the seed's own width
    ell_width: int = 0

    def __post_init__(self):
        if self.topology not in ("bernoulli", "fixed"):
            _bad(self, "topology", "must be 'bernoulli' or 'fixed'")
        if isinstance(self.ell_width, bool) or not isinstance(self.ell_width, int) or self.ell_width < 0:
            _bad(self, "ell_width", "must be an integer >= 0")


@dataclasses.dataclass(frozen=True)
class OptimiserConfig:
    """The gradient steps (App. C): AdamW, clip 1.0, warmup-cosine 1e-7 -> 1e-3 -> 1e-5."""

    steps: int = 2010
    weight_decay: float = 1e-4
    clip_norm: float = 1.0
    lr_init: float = 1e-7
    lr_peak: float = 1e-3
    lr_end: float = 1e-5
    warmup_steps: int = 10
    decay_steps: int = 2000
    # Per-module learning rates: ((dotted path prefix, factor), ...), e.g. (("readout.linear", 0.0),) freezes
    # the ridge-fitted linear path while f_θ and the MLP branch train; the longest matching prefix wins.
    module_lr: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if not isinstance(self.steps, int) or self.steps < 0:
            _bad(self, "steps", "must be a non-negative integer")
        object.__setattr__(self, "module_lr", tuple(tuple(m) for m in self.module_lr))
        if any(len(m) != 2 or not isinstance(m[0], str) or not m[1] >= 0 for m in self.module_lr):
            _bad(self, "module_lr", "must be (path prefix, factor >= 0) pairs")


@dataclasses.dataclass(frozen=True)
class BpttConfig:
    """What the gradient steps descend, and which step's parameters are kept (not in the paper; see
    docs/results/esl_recipe.md)."""

    # "teacher": demo inputs (Alg. 1); "closed": own last predicted point, gradient stopped there;
    # "rollout": own last predicted point with the gradient through it (BPTT over the whole drawing)
    feedback: str = "teacher"
    # "demos", the loss of Alg. 1 on the training demos' windows; "inner_folds", each training demo drawn
    # closed loop by the ridge readout of the others, only f_θ trained (variable projection,
    # esl_mjx.learn.inner_folds; needs the ESL's warm start).
    objective: str = "demos"
    # How each inner-fold drawing is scored (objective="inner_folds" only): "chunks", the squared error of the
    # i-th drawn against the i-th demo point; "soft_dtw", the soft-DTW divergence of the two paths (timing
    # not charged, as by the Fréchet distance), smoothing soft_dtw_gamma in model units².
    inner_loss: str = "chunks"
    soft_dtw_gamma: float = 1e-3
    # Which step's f_θ is kept (esl_mjx.learn.step_selection): "final", the last; "inner_demo", the best
    # (step 0 included) every checkpoint_every steps by the closed-loop Fréchet of the last training demo,
    # which the objective then leaves out (objective="inner_folds" only).
    selection: str = "final"

    def __post_init__(self):
        if self.feedback not in FEEDBACK:
            _bad(self, "feedback", f"must be one of {', '.join(FEEDBACK)}")
        if self.objective not in OBJECTIVES:
            _bad(self, "objective", f"must be one of {', '.join(OBJECTIVES)}")
        if self.inner_loss not in INNER_LOSSES:
            _bad(self, "inner_loss", f"must be one of {', '.join(INNER_LOSSES)}")
        if self.inner_loss != "chunks" and self.objective != "inner_folds":
            _bad(self, "inner_loss", "applies to objective='inner_folds' only")
        if not self.soft_dtw_gamma > 0:
            _bad(self, "soft_dtw_gamma", "must be > 0")
        if self.selection not in BPTT_SELECTIONS:
            _bad(self, "selection", f"must be one of {', '.join(BPTT_SELECTIONS)}")
        if self.selection == "inner_demo" and self.objective != "inner_folds":
            _bad(self, "selection", "'inner_demo' needs objective='inner_folds'")


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """The training windows and what is added to them (not in the paper; see docs/results/esl_recipe.md)."""

    # The paper's windows are non-overlapping (stride 49, 20 per demo). stride 48 makes a window's last
    # target the next window's input (what the closed loop feeds back); n_windows pads the demos with
    # their final point to that many windows (21 = the closed loop's queries).
    window_stride: int = 49
    n_windows: int = 0  # 0: as many as fit
    input_noise: float = 0.0  # std (model units) of Gaussian noise on the training inputs
    extra_noise: float = 0.0  # > 0: the ridge fits also get as many noisy copies at this std (beside input_noise's)
    noise_from_window: int = 0  # windows before this one get no input noise (1: the exact start point)
    start_noise: float = 0.0  # std (model units) of a random displacement of each training drawing's start
    mixup: bool = False  # also train on random convex combinations of pairs of training demos
    # Also train on every training demo moved onto every other's start, the move fading out toward the
    # goal (esl_mjx.data.transplant): D demos become D²; inner folds transplant only their own demos.
    start_transplants: bool = False

    def __post_init__(self):
        if not self.start_noise >= 0:
            _bad(self, "start_noise", "must be >= 0")
        if self.input_noise < 0 or not self.extra_noise >= 0:
            _bad(self, "input_noise" if self.input_noise < 0 else "extra_noise", "must be >= 0")
        if not 1 <= self.window_stride <= 49:
            _bad(self, "window_stride", "must be in [1, 49]")
        if self.n_windows < 0 or self.noise_from_window < 0:
            _bad(self, "n_windows" if self.n_windows < 0 else "noise_from_window", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class ReadoutConfig:
    """The ESL's readout g_θ and the ridge fits (the ESN's readout, the ESL's warm start)."""

    # g_θ (not in the paper; docs/results/esl_recipe.md): "mlp" is the paper's N -> hidden -> chunk MLP; "linear+mlp"
    # adds a linear path W_lin x + b from the full state and zero-initialises the last layers of the MLP
    # and of f_θ, so the fresh ESL computes its reservoir's ESN. warm_start fits W_lin, b by the ESN's
    # ridge regression (``ridge``, same noisy copies) before BPTT.
    kind: str = "mlp"
    warm_start: bool = False
    ridge: float = 1e-6  # λ of the ridge fit
    washout: int = 0
    warm_ridges: tuple[float, ...] = ()  # non-empty: λ (ESN, ESL warm start) is the one of these that draws best
    # ... "best" = lowest closed-loop Fréchet averaged over these feedback-noise scales (LASA units; one
    # noisy drawing per demo each): (0.0,) scores the clean drawing only, (0.0, 1.0) also its robustness
    warm_score_noise: tuple[float, ...] = (0.0,)
    # How λ is chosen among warm_ridges (esl_mjx.learn.ridge_selection): "inner_folds" leave-one-out
    # inside the training demos; "training_demos" on the fitted demos themselves.
    ridge_selection: str = "training_demos"
    # Non-empty: the std (model units) of the ridge fit's noisy copies is chosen with λ among these
    # (DART-style copies: displaced inputs, clean targets): the value of data.<warm_noise_field> for the fit
    # ("input_noise": in place of the copies at data.input_noise; "extra_noise": beside them).
    warm_noises: tuple[float, ...] = ()
    warm_noise_field: str = "input_noise"
    # What "best" is: "frechet" the mean Fréchet above; "recovery" the rule J of docs/recovery.md (the
    # mean Fréchet plus a cost for ρ_tail above a bar after pushes: esl_mjx.learn.ridge_selection.RECOVERY).
    ridge_rule: str = "frechet"

    def __post_init__(self):
        if self.ridge < 0 or self.washout < 0:
            _bad(self, "ridge" if self.ridge < 0 else "washout", "must be >= 0")
        if self.kind not in ("mlp", "linear+mlp"):
            _bad(self, "kind", "must be 'mlp' or 'linear+mlp'")
        if self.ridge_selection not in ("training_demos", "inner_folds"):
            _bad(self, "ridge_selection", "must be 'training_demos' or 'inner_folds'")
        if any(r < 0 for r in self.warm_ridges):
            _bad(self, "warm_ridges", "must be >= 0")
        if not self.warm_score_noise or any(not v >= 0 for v in self.warm_score_noise):
            _bad(self, "warm_score_noise", "needs one or more scales >= 0")
        if any(not v >= 0 for v in self.warm_noises):
            _bad(self, "warm_noises", "must be >= 0")
        if self.warm_noise_field not in ("input_noise", "extra_noise"):
            _bad(self, "warm_noise_field", "must be 'input_noise' or 'extra_noise'")
        if self.ridge_rule not in ("frechet", "recovery"):
            _bad(self, "ridge_rule", "must be 'frechet' or 'recovery'")


@dataclasses.dataclass(frozen=True)
class EvaluationConfig:
    """What the scored drawings are, beside the clean ones."""

    start_radii: tuple[float, ...] = (2.0, 5.0)  # start-perturbation circles (LASA units), start_angles on each
    start_angles: int = 8
    convergence_tol: float = 1.0  # LASA units: "reached the end point" (drawings continued to twice the demo)
    noise_scales: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 4.0)
    noise_repeats: int = 3
    latency_repeats: int = 50
    # Pushes (esl_mjx.learn.push): the pen displaced by r after the queries at about a quarter and a half
    # of the drawing, push_angles directions each, the drawing continued closed loop; () = none.
    push_radii: tuple[float, ...] = (2.0, 5.0, 10.0)
    push_angles: int = 8

    def __post_init__(self):
        if self.start_angles < 1 or any(not r > 0 for r in self.start_radii) or not self.convergence_tol > 0:
            _bad(self, "start_angles" if self.start_angles < 1 else "convergence_tol" if not self.convergence_tol > 0
                 else "start_radii", "must be > 0")
        if self.push_angles < 1 or any(not r > 0 for r in self.push_radii):
            _bad(self, "push_angles" if self.push_angles < 1 else "push_radii", "must be > 0")


# part name -> its class, in the order of config.json
PARTS: dict[str, type] = {"reservoir": ReservoirConfig, "optimiser": OptimiserConfig, "bptt": BpttConfig,
                          "data": DataConfig, "readout": ReadoutConfig, "evaluation": EvaluationConfig}
_RENAMED = {"bptt_selection": ("bptt", "selection"), "readout": ("readout", "kind")}
# The flat layout (before the parts): each old key -> (part, field). Kept so that older run directories read.
FLAT_KEYS: dict[str, tuple[str, str]] = {
    **{f.name: (part, f.name) for part, c in PARTS.items() for f in dataclasses.fields(c)
       if (part, f.name) not in _RENAMED.values()},
    **_RENAMED}


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Every knob of one run; defaults are the paper's (App. C) unless stated."""

    model: str = "esl"
    shape: str = "Sshape"
    seed: int = 0
    # Protocol (esl_mjx.learn.protocol): "train" scores the 7 training demos (the paper's); "heldout"
    # trains on 6 and scores demo ``fold`` (None: every fold in turn, their mean).
    protocol: str = "train"
    fold: int | None = None
    # Learnable layers (ESL, FF): hidden 48 puts the ESL at the ESN's parameter count (~0.48 M).
    hidden: int = 48
    # FF + temporal ensembling (ACT): weights exp(-m i), query every `period` points.
    ens_m: float = 0.01
    ens_period: int = 24
    checkpoint_every: int = 500  # gradient steps between checkpoints (and inner-demo scores, bptt.selection)
    reservoir: ReservoirConfig = dataclasses.field(default_factory=ReservoirConfig)
    optimiser: OptimiserConfig = dataclasses.field(default_factory=OptimiserConfig)
    bptt: BpttConfig = dataclasses.field(default_factory=BpttConfig)
    data: DataConfig = dataclasses.field(default_factory=DataConfig)
    readout: ReadoutConfig = dataclasses.field(default_factory=ReadoutConfig)
    evaluation: EvaluationConfig = dataclasses.field(default_factory=EvaluationConfig)

    def __post_init__(self):
        def bad(name, why):
            _bad(self, name, why)
        for part, cls in PARTS.items():
            if not isinstance(getattr(self, part), cls):
                bad(part, f"must be a {cls.__name__}")
        if self.model not in MODELS:
            bad("model", f"unknown model; valid: {', '.join(MODELS)}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            bad("seed", "must be a non-negative integer")
        if self.hidden < 1:
            bad("hidden", "must be >= 1")
        if not 1 <= self.ens_period <= 48:
            bad("ens_period", "must be in [1, 48]")
        if self.bptt.objective == "inner_folds" and not self.readout.warm_start:
            _bad(self.bptt, "objective", "'inner_folds' needs readout.warm_start=True (model='esl', "
                                         "readout.kind='linear+mlp')")
        # a transplant of the left-out demo is that demo's shape
        if self.data.start_transplants and self.bptt.objective == "inner_folds":
            _bad(self.data, "start_transplants", "does not combine with objective='inner_folds'")
        if self.readout.warm_start and (self.model != "esl" or self.readout.kind != "linear+mlp"):
            _bad(self.readout, "warm_start", "needs model='esl' and readout.kind='linear+mlp'")
        if self.checkpoint_every < 1:
            bad("checkpoint_every", "must be >= 1")
        check_protocol(self.protocol, self.fold)
        if self.model in ("esl", "esn"):  # the same checks (and S >= 1 warning) as build_reservoir, before any compute
            from esl_mjx.models.reservoir import check_hyperparameters

            r = self.reservoir
            check_hyperparameters(r.n_nodes, r.connectivity, r.leak, r.spectral_radius, r.input_scale)

    def windows(self, pos):
        """The training windows of normalised demos ``pos`` (D, T, 2) under this config (with
        ``data.start_transplants``, of the D² demos :func:`~esl_mjx.data.transplant.transplant_starts` makes)."""
        from esl_mjx.data.transplant import transplant_starts
        from esl_mjx.data.windows import WINDOW, make_windows
        if self.data.start_transplants:
            pos = transplant_starts(pos)
        return make_windows(pos, WINDOW, stride=self.data.window_stride, n_windows=self.data.n_windows or None)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # each part nested as its own dict

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        """The config of a ``config.json``, nested or in the flat layout before the parts (each old key
        moved to its part, :data:`FLAT_KEYS`); an unknown key is refused, naming it."""
        top: dict[str, Any] = {}
        parts: dict[str, dict[str, Any]] = {part: {} for part in PARTS}
        for k, v in d.items():
            if k in PARTS and isinstance(v, dict):
                for name, value in v.items():
                    _put(parts[k], f"{k}.{name}", name, value)
            elif k in FLAT_KEYS:
                part, name = FLAT_KEYS[k]
                _put(parts[part], k, name, v)
            else:
                top[k] = v
        # run directories written before "bernoulli" became the default hold no topology
        parts["reservoir"].setdefault("topology", "fixed")
        for part, cls_ in PARTS.items():
            unknown = set(parts[part]) - {f.name for f in dataclasses.fields(cls_)}
            if unknown:
                raise InvalidConfigError(f"unknown config keys {sorted(f'{part}.{k}' for k in unknown)}")
        return config_from_dict(cls, {**top, **{p: config_from_dict(c, parts[p]) for p, c in PARTS.items()}})


def _put(part: dict[str, Any], key: str, name: str, value: Any) -> None:
    if name in part:
        raise InvalidConfigError(f"config key {key!r} given twice (flat and in its part)")
    part[name] = value


def config_from_dict(cls, d: dict[str, Any]):
    """``cls(**d)`` of a frozen config dataclass read back from JSON: unknown keys are refused
    (typed error naming them) and JSON lists become the tuples the dataclass holds."""
    unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise InvalidConfigError(f"unknown config keys {sorted(unknown)}")
    return cls(**{k: _tuples(v) for k, v in d.items()})


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v
