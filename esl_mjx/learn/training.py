"""Training per Algorithm 1 and App. C: BPTT through the reservoir in ``lax.scan``, batched over demos.

The optimiser is AdamW (weight decay 1e-4) after global-norm clipping (1.0), with a linear
warmup 1e-7 -> 1e-3 over 10 steps and a cosine decay to 1e-5 over the next 2000. It is
handed only the ``nnx.Param`` state, so the fixed reservoir is never updated (this is what
``nnx.Optimizer(model, tx, wrt=nnx.Param)`` does, written functionally so the step jits
with the fixed arrays as arguments and can be vmapped over reservoirs in the grid search).

Tricks beyond the paper, both off by default (see docs/results/variants.md):
``feedback="closed"`` feeds the model its own last predicted point as the next window's
input (gradient stopped through the feedback), which is exactly what it sees when
drawing; ``feedback="rollout"`` does the same with the gradient flowing through the fed-back
point too, so the loss is that of the closed-loop drawing itself (BPTT over all its queries);
``input_noise`` adds Gaussian noise to every input, teaching it to correct drift;
``objective="inner_folds"`` descends a different loss: each training demo drawn by the ridge
readout of the others, f_θ alone trained (:mod:`esl_mjx.learn.inner_folds`).
``mixup`` adds, at every step, one convex combination of two training demos per demo
(:func:`mix_demos`): drawings from starts between the demos', which is what a held-out demo is.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import nnx

from esl_mjx.errors import InvalidConfigError
from esl_mjx.models.esl import EchoStateLayer
from esl_mjx.models.feedforward import FeedForward
from esl_mjx.models.reservoir import input_drive, leaky_step
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.inner_folds import inner_fold_loss

__all__ = ["TrainState", "make_schedule", "make_optimizer", "scale_by_module", "hold_frozen", "mix_demos", "train_only", "loss_fn", "teacher_forced_outputs", "make_train_step", "init_train_state"]


class TrainState(NamedTuple):
    """Everything that changes during training, of every pipeline (LASA, sim end to end): a pytree,
    checkpointed as ``{"state": TrainState, "norm": Normaliser}`` (:func:`esl_mjx.learn.run_dir.checkpoint_tree`)."""

    step: jax.Array  # () int32
    trainable: nnx.State  # the nnx.Param leaves
    opt_state: optax.OptState
    key: jax.Array  # (2,) uint32 PRNG key data: the training noise (LASA) or the arms' noise keys (sim)


def make_schedule(cfg: RunConfig) -> optax.Schedule:
    """1e-7 -> 1e-3 (linear, 10 steps) -> 1e-5 (cosine, 2000 steps), then constant."""
    opt = cfg.optimiser
    return optax.warmup_cosine_decay_schedule(opt.lr_init, opt.lr_peak, opt.warmup_steps,
                                              opt.warmup_steps + opt.decay_steps, opt.lr_end)


def make_optimizer(cfg: RunConfig) -> optax.GradientTransformation:
    """AdamW under global-norm clipping (App. C); ``cfg.optimiser.module_lr`` scales some modules' steps."""
    tx = optax.chain(optax.clip_by_global_norm(cfg.optimiser.clip_norm),
                     optax.adamw(make_schedule(cfg), weight_decay=cfg.optimiser.weight_decay))
    return optax.chain(tx, scale_by_module(dict(cfg.optimiser.module_lr))) if cfg.optimiser.module_lr else tx


def scale_by_module(factors: dict[str, float]) -> optax.GradientTransformation:
    """Multiplies each leaf's update by the factor of the longest dotted-path prefix in ``factors``
    that names it (1 where none does): per-module learning rates, decay included, of an
    optimiser whose update is linear in its learning rate (Adam, AdamW, SGD). A factor 0 freezes.

    >>> import jax.numpy as jnp, optax
    >>> tx = scale_by_module({"readout": 0.5, "readout.linear": 0.0})
    >>> g = {"embed": {"w": jnp.ones(2)}, "readout": {"linear": jnp.ones(1), "mlp": jnp.ones(1)}}
    >>> u, _ = tx.update(g, tx.init(g))
    >>> [float(x.sum()) for x in jax.tree.leaves(u)]
    [2.0, 0.0, 0.5]
    """
    def update(updates, state, params=None):
        return jax.tree_util.tree_map_with_path(lambda path, u: u * _module_factor(factors, path), updates), state

    return optax.GradientTransformation(lambda params: optax.EmptyState(), update)


def _module_factor(factors: dict[str, float], path) -> float:
    """The factor of the longest dotted-path prefix in ``factors`` naming the leaf at ``path`` (1 if none)."""
    name = ".".join(_key_name(p) for p in path)
    hits = [k for k in factors if name == k or name.startswith(k + ".")]
    return factors[max(hits, key=len)] if hits else 1.0


def hold_frozen(tree, factors: dict[str, float]):
    """``tree`` with every leaf whose module factor (:func:`scale_by_module`'s) is 0 through
    ``lax.stop_gradient``: a loss of it has an exactly zero gradient there, which the backward pass
    then never forms (a frozen 5000-wide readout's weight gradient is a product the size of a forward).

    >>> import jax.numpy as jnp
    >>> t = {"readout": {"linear": jnp.ones(2), "mlp": jnp.ones(2)}}
    >>> g = jax.grad(lambda t: sum(x.sum() for x in jax.tree.leaves(hold_frozen(t, {"readout.linear": 0.0}))))(t)
    >>> [float(x.sum()) for x in jax.tree.leaves(g)]
    [0.0, 2.0]
    """
    return jax.tree_util.tree_map_with_path(
        lambda path, x: jax.lax.stop_gradient(x) if _module_factor(factors, path) == 0 else x, tree)


def train_only(tx: optax.GradientTransformation, trainable, modules) -> optax.GradientTransformation:
    """``tx`` on the top-level ``modules`` of ``trainable`` only; every other leaf gets a zero update.

    The frozen leaves see neither the update nor weight decay, and ``tx``'s global-norm
    clipping is over the trained leaves alone. ``modules`` empty: ``tx`` itself (all trained).
    Unknown names raise :class:`InvalidConfigError` naming them and the valid ones.

    >>> import jax.numpy as jnp, optax
    >>> params = {"embed": jnp.ones(2), "readout": jnp.ones(3)}
    >>> tx = train_only(optax.sgd(1.0), params, ("embed",))
    >>> u, _ = tx.update({"embed": jnp.ones(2), "readout": jnp.ones(3)}, tx.init(params), params)
    >>> float(u["embed"].sum()), float(u["readout"].sum())
    (-2.0, 0.0)
    """
    modules = tuple(modules)
    if not modules:
        return tx
    names = sorted(_top_level(trainable))
    bad = [m for m in modules if m not in names]
    if bad:
        raise InvalidConfigError(f"train_only: no trainable module {bad[0]!r}; valid: {', '.join(names)}")

    def labels(tree):
        return jax.tree_util.tree_map_with_path(
            lambda path, _: "train" if _key_name(path[0]) in modules else "frozen", tree)

    return optax.multi_transform({"train": tx, "frozen": optax.set_to_zero()}, labels)


def _key_name(entry) -> str:
    return str(getattr(entry, "key", getattr(entry, "name", entry)))


def _top_level(tree) -> set[str]:
    return {_key_name(path[0]) for path, _ in jax.tree_util.tree_leaves_with_path(tree)}


def mix_demos(key: jax.Array, inputs: jax.Array, targets: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The windows of ``D`` demos followed by those of ``D`` random mixtures of pairs of them.

    Mixture ``i`` is ``w_i demo_i + (1 - w_i) demo_j`` with ``j ≠ i`` uniform and ``w_i ~ U(0, 1)``,
    inputs and targets alike. LASA demos are time-aligned drawings of one shape that start apart
    and meet at the goal, so a mixture is a plausible demo from a start between theirs; windows
    are slices of the demos and normalisation is affine, so mixing the windows is mixing the demos.
    inputs (D, W, d), targets (D, W, chunk, d) -> (2D, W, d), (2D, W, chunk, d).

    >>> import jax, jax.numpy as jnp
    >>> x, y = mix_demos(jax.random.key(0), jnp.array([[[0.0]], [[1.0]]]), jnp.zeros((2, 1, 1, 1)))
    >>> x.shape, bool(((x >= 0) & (x <= 1)).all())
    ((4, 1, 1), True)
    """
    n = inputs.shape[0]
    kj, kw = jax.random.split(key)
    j = (jnp.arange(n) + jax.random.randint(kj, (n,), 1, max(n, 2))) % n
    w = jax.random.uniform(kw, (n,), inputs.dtype)

    def mix(a):
        wa = w.reshape((n,) + (1,) * (a.ndim - 1))
        return wa * a + (1 - wa) * a[j]

    return jnp.concatenate([inputs, mix(inputs)]), jnp.concatenate([targets, mix(targets)])


def loss_fn(trainable: nnx.State, fixed: nnx.State, graphdef: nnx.GraphDef, inputs: jax.Array,
            targets: jax.Array, key: jax.Array, feedback: str, noise: float, noise_from: int = 0,
            start_noise: float = 0.0, mixup: bool = False) -> jax.Array:
    """Mean squared error over all windows of all demos (Alg. 1), model units.

    inputs (D, W, d) and targets (D, W, chunk, d) are normalised windows; the state starts at 0.
    ``feedback``: ``"teacher"``, ``"closed"`` or ``"rollout"`` (module docstring). ``start_noise``
    displaces each drawing's start (window 0's input) by a Gaussian draw; the targets stay the
    demo's, so the model learns to return to the demo from starts it never saw. ``mixup``
    trains on the demos and as many mixtures of them (:func:`mix_demos`).
    """
    model = nnx.merge(graphdef, trainable, fixed)
    if mixup:
        key, km = jax.random.split(key)
        inputs, targets = mix_demos(km, inputs, targets)
    if start_noise:
        key, k0 = jax.random.split(key)
        inputs = inputs.at[:, 0].add(start_noise * jax.random.normal(k0, inputs[:, 0].shape, inputs.dtype))
    through = feedback == "rollout"
    if feedback == "teacher":  # every input is known: embed and read out all windows at once, scan the reservoir only
        mask = (jnp.arange(inputs.shape[1]) >= noise_from)[None, :, None]
        u = inputs + mask * noise * jax.random.normal(key, inputs.shape, inputs.dtype)
        return jnp.mean((teacher_forced_outputs(model, u) - targets) ** 2)
    keys = jax.random.split(key, inputs.shape[1])

    def step(c, xs):
        carry, prev_last, first = c
        u_demo, k, i = xs
        u = jnp.where(first, u_demo, prev_last if through else jax.lax.stop_gradient(prev_last))
        u = u + (i >= noise_from) * noise * jax.random.normal(k, u.shape, u.dtype)
        carry, y = model(carry, u)  # y (D, chunk, d)
        return (carry, y[:, -1], jnp.zeros((), bool)), y

    init = (model.initialize_carry(inputs.shape[:1]), inputs[:, 0], jnp.ones((), bool))
    _, ys = jax.lax.scan(step, init, (jnp.swapaxes(inputs, 0, 1), keys, jnp.arange(inputs.shape[1])))  # (W, D, chunk, d)
    return jnp.mean((jnp.swapaxes(ys, 0, 1) - targets) ** 2)


def teacher_forced_outputs(model: nnx.Module, u: jax.Array) -> jax.Array:
    """Chunks (D, W, chunk, d) of a model fed the window inputs ``u`` (D, W, d), state from 0.

    Same numbers as stepping the cell window by window; for an :class:`EchoStateLayer` only
    the reservoir recursion is in the ``lax.scan`` (f_θ and g_θ run on all windows at once,
    which is several times faster on CPU), and a :class:`FeedForward` needs no scan at all.
    """
    if isinstance(model, FeedForward):
        return model(model.initialize_carry(u.shape[:-1]), u)[1]
    if not isinstance(model, EchoStateLayer):  # any other cell: step it
        def step(carry, u_t):
            return model(carry, u_t)
        _, ys = jax.lax.scan(step, model.initialize_carry(u.shape[:1]), jnp.swapaxes(u, 0, 1))
        return jnp.swapaxes(ys, 0, 1)
    res = model.reservoir()
    drive = input_drive(res, u) + model.embed(u)  # (D, W, N)

    def step(x, d_t):
        x = leaky_step(res, x, d_t)
        return x, x
    _, xs = jax.lax.scan(step, model.initialize_carry(u.shape[:1]), jnp.swapaxes(drive, 0, 1))
    return model.readout(jnp.swapaxes(xs, 0, 1))  # (D, W, chunk, d)


def make_train_step(graphdef: nnx.GraphDef, cfg: RunConfig):
    """Pure ``(TrainState, fixed, inputs, targets) -> (TrainState, metrics)``; jit or vmap it outside.

    ``metrics``: ``loss`` (before the update), ``grad_norm`` (global norm before clipping),
    ``clipped`` (whether ``clip_by_global_norm`` scaled this step's gradient down) and ``lr`` (the
    schedule's rate of this update, before any per-module factor).
    """
    tx, schedule = make_optimizer(cfg), make_schedule(cfg)
    noise = cfg.data.input_noise

    def train_step(state: TrainState, fixed, inputs, targets):
        key, sub = jax.random.split(jax.random.wrap_key_data(state.key))
        if cfg.bptt.objective == "inner_folds":  # cfg.readout.ridge: the warm start's λ (the pipeline puts it there)
            loss, grads = jax.value_and_grad(inner_fold_loss)(state.trainable, fixed, graphdef, inputs, targets,
                                                              sub, cfg.readout.ridge, noise, cfg.data.noise_from_window,
                                                              loss=cfg.bptt.inner_loss, gamma=cfg.bptt.soft_dtw_gamma)
        else:
            loss, grads = jax.value_and_grad(loss_fn)(state.trainable, fixed, graphdef, inputs, targets,
                                                      sub, cfg.bptt.feedback, noise, cfg.data.noise_from_window,
                                                      cfg.data.start_noise, cfg.data.mixup)
        updates, opt_state = tx.update(grads, state.opt_state, state.trainable)
        trainable = optax.apply_updates(state.trainable, updates)
        grad_norm = optax.global_norm(grads)
        metrics = {"loss": loss, "grad_norm": grad_norm, "clipped": grad_norm > cfg.optimiser.clip_norm,
                   "lr": schedule(state.step)}
        return TrainState(state.step + 1, trainable, opt_state, jax.random.key_data(key)), metrics

    return train_step


def init_train_state(cfg: RunConfig, trainable: nnx.State, tx: optax.GradientTransformation | None = None,
                     stream: int = 1) -> TrainState:
    """Step 0 with a fresh state of ``tx`` (default :func:`make_optimizer` of ``cfg``); the key is
    ``fold_in(key(cfg.seed), stream)``: stream 1 the LASA input noise, 6 the sim's arm noise keys."""
    opt_state = (make_optimizer(cfg) if tx is None else tx).init(trainable)
    key = jax.random.key_data(jax.random.fold_in(jax.random.key(cfg.seed), stream))
    return TrainState(jnp.zeros((), jnp.int32), trainable, opt_state, key)
