"""Training one model across shapes: data, the teacher-forced loss, the step, the ESN fit.

Alg. 1 batched over shapes and demos: every step draws ``demos_per_step`` demos of every
shape, so a batch is (S, D) sequences of W windows. Two things make it cheap on a CPU:

1. The conditioner runs once per step outside the time loop: the image tokens (S, 1, d)
   once per shape, and with teacher forcing the drive ``W_in u + f_θ(u, T)`` of all
   (S, D, W) windows in one batched call, since it does not depend on the state.
2. The time loop holds the reservoir alone: :func:`~esl_mjx.models.reservoir.leaky_step`,
   the same step (and matvec kernel: native on the CPU) as every other path. With the paper's
   reservoir BPTT keeps the leak path ``(1 - α) x(t-1)`` and the tanh but stops the gradient through
   ``W x(t-1)`` (its Jacobian is ~αS = 0.05 of the leak's 0.75): no backward gather. The forward pass
   is exact; ``tests/test_multitask.py`` bounds the gradient error. Where αS is not small
   (:func:`cuts_w_gradient`: αS > 0.1, e.g. the single-task ESL's 0.95 · 0.75) the gradient is exact.

The optimiser and train state are the single-task ones (:mod:`esl_mjx.learn.training`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from esl_mjx.data import character_image, lasa
from esl_mjx.models.esn import ridge
from esl_mjx.multitask.model import model_inputs, task_inputs
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.models.reservoir import Reservoir, input_drive, leaky_step
from esl_mjx.learn.config import NOISE_COPIES
from esl_mjx.learn.training import hold_frozen, make_optimizer, make_schedule
from esl_mjx.data.windows import Normaliser, fit_normaliser, noisy_copies, normalise

__all__ = ["MultiTaskData", "train_demo_ids", "prepare_data", "demo_images", "training_demos", "CUT_MAX_LEAK_RADIUS",
           "cuts_w_gradient", "reservoir_scan",
           "chunks_teacher_forced", "loss_fn", "make_train_step", "readout_states", "set_linear", "fit_esn",
           "warm_start_esl", "refit_linear", "refit_state"]


class MultiTaskData(NamedTuple):
    """Everything a run trains and evaluates on; windows in model units."""

    shapes: tuple[str, ...]
    demos: np.ndarray  # (S, 7, 1000, 2) dataset units, every demo
    train_ids: np.ndarray  # (S, D) demo indices used for training
    inputs: jax.Array  # (S, D, W, 2) normalised window inputs of the training demos
    targets: jax.Array  # (S, D, W, 48, 2)
    images: jax.Array  # (S, H, H, 1)
    norm: Normaliser


def train_demo_ids(n_shapes: int, heldout: bool, train_idx: tuple[int, ...] | None = None) -> np.ndarray:
    """(S, D) training demo indices: ``train_idx`` of every shape if given, else all 7 or, with
    ``heldout``, the first 6 (the legacy held-out model, which leaves demo 6 out)."""
    ids = np.asarray(train_idx) if train_idx is not None else np.arange(6 if heldout else 7)
    return np.tile(ids, (n_shapes, 1))


def prepare_data(cfg: MultiTaskConfig, heldout: bool = False,
                 train_idx: tuple[int, ...] | None = None) -> MultiTaskData:
    """Loads the shapes, draws their images, fits one normaliser over all training demos.

    ``train_idx`` (a protocol's fold, :func:`esl_mjx.learn.protocol.split`): train on those demos
    of every shape, and draw each character image from them alone, since the image
    (:mod:`esl_mjx.data.character_image`) is splatted from demos and would otherwise show the
    held-out one. Without it the image is of all 7 demos (the train protocol, and the legacy
    ``heldout`` model, kept as it was).
    """
    demos = np.stack([lasa.load(s).pos for s in cfg.shapes]).astype(np.float32)  # (S, 7, 1000, 2)
    ids = train_demo_ids(len(cfg.shapes), heldout, train_idx)
    train = np.take_along_axis(demos, ids[:, :, None, None], axis=1)  # (S, D, 1000, 2)
    norm = fit_normaliser(train)
    s, d = train.shape[:2]
    w = cfg.run.windows(normalise(jnp.asarray(train.reshape(s * d, *train.shape[2:])), norm))
    if train_idx is None:
        images = character_image.check_images(character_image.character_images(cfg.shapes, cfg.image_size),
                                              cfg.image_size)
    else:
        images = demo_images(train, cfg.image_size)
    return MultiTaskData(cfg.shapes, demos, ids, w.inputs.reshape(s, d, *w.inputs.shape[1:]),
                         w.targets.reshape(s, d, *w.targets.shape[1:]), jnp.asarray(images), norm)


def demo_images(demos: np.ndarray, size: int) -> np.ndarray:
    """Character images (S, size, size, 1) drawn from ``demos`` (S, D, T, 2) alone, one per shape."""
    images = np.stack([character_image.rasterise(t.reshape(-1, 2), size) for t in demos])[..., None]
    return character_image.check_images(images, size)


def training_demos(data: MultiTaskData) -> np.ndarray:
    """The demos a run trains on (S, D, T, 2), dataset units."""
    return np.take_along_axis(data.demos, data.train_ids[:, :, None, None], axis=1)


CUT_MAX_LEAK_RADIUS = 0.1  # αS at or below which the gradient through W x(t-1) is dropped (module docstring)


def cuts_w_gradient(run) -> bool:
    """Whether BPTT of a run (a :class:`~esl_mjx.learn.config.RunConfig`) drops the gradient through
    ``W x(t-1)``: its Jacobian's scale αS is small beside the leak path's 1 - α.

    >>> from esl_mjx.learn.config import ReservoirConfig, RunConfig
    >>> longer = RunConfig(reservoir=ReservoirConfig(spectral_radius=0.95, leak=0.75))
    >>> cuts_w_gradient(RunConfig()), cuts_w_gradient(longer)
    (True, False)
    """
    return run.reservoir.leak * run.reservoir.spectral_radius <= CUT_MAX_LEAK_RADIUS


def reservoir_scan(res: Reservoir, drive: jax.Array, cut: bool = True) -> jax.Array:
    """States x(1..W) (W, ..., N) from x(0) = 0 for drives (W, ..., N): :func:`leaky_step`; with ``cut``
    the gradient through ``W x(t-1)`` is stopped (module docstring), else it is the exact one."""

    def step(x, d):
        if not cut:
            x = leaky_step(res, x, d)
            return x, x
        held = jax.lax.stop_gradient(x)
        # value: leaky_step(res, x, d) exactly (x - held is 0); gradient: the leak path alone
        x = leaky_step(res, held, d) + (1 - res.leak) * (x - held)
        return x, x

    return jax.lax.scan(step, jnp.zeros(drive.shape[1:], drive.dtype), drive)[1]


def chunks_teacher_forced(model: nnx.Module, name: str, inputs: jax.Array, images: jax.Array,
                          cut: bool = True) -> jax.Array:
    """Predicted chunks (S, D, W, 48, 2) for window inputs (S, D, W, 2), model units; ``cut``:
    :func:`reservoir_scan`'s.

    The windows are laid out time-major as rows (W·S·D, ...) before any layer: the scan wants time
    first, and XLA:CPU runs a dense layer (bias included) and its gradient about 3x faster on rows than
    on (S, D, W, ...) arrays (docs/benchmarks.md, "The multi-task step")."""
    s, d, w = inputs.shape[:3]
    task = task_inputs(name, model, images)[:, 0]  # (S, k): one encoding per shape

    def rows(a):  # (S, D, W, ...) -> (W·S·D, ...)
        return jnp.moveaxis(a, 2, 0).reshape(w * s * d, *a.shape[3:])

    u, task = rows(inputs), rows(jnp.broadcast_to(task[:, None, None], (s, d, w, task.shape[-1])))
    if name in ("ff", "ff_ens"):
        y = model.readout(jnp.tanh(model.embed(u, task)))
    else:
        res = model.reservoir()
        u, t = model_inputs(name, u, task)
        drive = input_drive(res, u) + model.embed(u, t)  # (W·S·D, N), all windows in one call
        xs = reservoir_scan(res, drive.reshape(w, s * d, -1), cut)  # (W, S·D, N)
        y = model.readout(xs.reshape(w * s * d, -1))
    return jnp.moveaxis(y.reshape(w, s, d, *y.shape[1:]), 0, 2)


def loss_fn(trainable: nnx.State, fixed: nnx.State, graphdef: nnx.GraphDef, name: str, inputs: jax.Array,
            targets: jax.Array, images: jax.Array, key: jax.Array, noise: float, noise_from: int = 0,
            cut: bool = True) -> jax.Array:
    """Mean squared error over all windows of all (shape, demo) sequences, model units.

    Input noise skips the first ``noise_from`` windows (window axis 2 of inputs (S, D, W, 2)); ``cut``:
    :func:`reservoir_scan`'s."""
    model = nnx.merge(graphdef, trainable, fixed)
    mask = (jnp.arange(inputs.shape[2]) >= noise_from)[:, None]
    inputs = inputs + mask * noise * jax.random.normal(key, inputs.shape, inputs.dtype)
    return jnp.mean((chunks_teacher_forced(model, name, inputs, images, cut) - targets) ** 2)


def make_train_step(graphdef: nnx.GraphDef, cfg: MultiTaskConfig, with_metrics: bool = False):
    """Pure ``(state, fixed, inputs, targets, images) -> (state, loss)`` on the single-task train state
    (:func:`esl_mjx.learn.training.init_train_state`); jit it outside. ``with_metrics``: ``(state, metrics)``
    with ``loss``, ``grad_norm`` (global norm before clipping, of the trained leaves), ``clipped`` and ``lr``,
    as the single-task step. A module of ``run.optimiser.module_lr`` at factor 0 is frozen: its leaves stay
    bit-identical.

    Each step draws ``cfg.demos_per_step`` of the D training demos of every shape (without
    replacement); all D when ``demos_per_step >= D``. ``lr_scale`` (a traced scalar, optional) scales
    the step's update, i.e. the whole schedule, decay included: candidate rates share one compile.
    """
    tx, run, demos_per_step = make_optimizer(cfg.run), cfg.run, cfg.demos_per_step
    cut = cuts_w_gradient(run)
    schedule = make_schedule(run)
    # a frozen module enters the loss as a constant: its gradient is exactly 0 (and never formed), so
    # global-norm clipping (and the grad_norm metric) is over the trained leaves alone; the update's
    # factor 0 then also stops weight decay
    factors = dict(run.optimiser.module_lr)

    def train_step(state, fixed, inputs, targets, images, lr_scale=None):
        key, k_pick, k_noise = jax.random.split(jax.random.wrap_key_data(state.key), 3)
        s, d = inputs.shape[:2]
        if demos_per_step < d:
            pick = jax.vmap(lambda k: jax.random.permutation(k, d)[:demos_per_step])(jax.random.split(k_pick, s))
            inputs = jnp.take_along_axis(inputs, pick[:, :, None, None], axis=1)
            targets = jnp.take_along_axis(targets, pick[:, :, None, None, None], axis=1)
        loss, grads = jax.value_and_grad(lambda tr: loss_fn(hold_frozen(tr, factors), fixed, graphdef, run.model,
                                                            inputs, targets, images, k_noise, run.data.input_noise,
                                                            run.data.noise_from_window, cut))(state.trainable)
        updates, opt_state = tx.update(grads, state.opt_state, state.trainable)
        lr = schedule(state.step)  # the rate of this update
        if lr_scale is not None:  # AdamW's update is linear in its rate: the whole schedule scaled, one compile
            updates, lr = jax.tree.map(lambda u: u * lr_scale, updates), lr * lr_scale
        trainable = optax.apply_updates(state.trainable, updates)
        state = type(state)(step=state.step + 1, trainable=trainable, opt_state=opt_state, key=jax.random.key_data(key))
        if not with_metrics:
            return state, loss
        grad_norm = optax.global_norm(grads)
        return state, {"loss": loss, "grad_norm": grad_norm, "clipped": grad_norm > run.optimiser.clip_norm, "lr": lr}

    return train_step


def readout_states(model: nnx.Module, name: str, data: MultiTaskData, noise: float = 0.0, noise_from: int = 0,
                   copies: int = NOISE_COPIES, seed: int = 0) -> tuple[jax.Array, jax.Array]:
    """What a ridge readout is fitted on: teacher-forced states (B, N) of every training window (and,
    with ``noise``, of ``copies`` noisy copies of them) and their targets (B, 48·2), B = (copies + 1)·S·D·W.

    The drive is the model's own: ``W_in u + f_θ(u, image)`` for the ESL (whatever its conditioner holds:
    0 with ``zero_conditioner``, else random image features at init), ``W_in [u, one-hot]`` for the ESN.
    """
    s, d, w = data.inputs.shape[:3]
    pos, tgt = noisy_copies(data.inputs.reshape(s * d, w, 2), data.targets.reshape(s * d, *data.targets.shape[2:]),
                             noise, noise_from, copies, seed)
    res = model.reservoir()
    pos = pos.reshape(-1, s, d, w, 2)  # (copies + 1, S, D, W, 2)
    u, task = model_inputs(name, pos, task_inputs(name, model, data.images)[:, None])  # task (S, 1, 1, k) or None
    drive = (input_drive(res, u) + model.embed(u, task)).reshape(-1, w, res.w_in.shape[0])  # (B', W, N)
    xs = jnp.moveaxis(reservoir_scan(res, jnp.moveaxis(drive, 1, 0)), 0, 1)  # (B', W, N)
    return xs.reshape(-1, xs.shape[-1]), tgt.reshape(-1, tgt.shape[-2] * tgt.shape[-1])


def set_linear(model: nnx.Module, w: np.ndarray, b: np.ndarray) -> nnx.Module:
    """Writes a ridge solution (W (N, K), b (K,)) into ``model.readout.linear`` (in place)."""
    model.readout.linear.kernel[...] = jnp.asarray(w, jnp.float32)
    model.readout.linear.bias[...] = jnp.asarray(b, jnp.float32)
    return model


def fit_esn(model: nnx.Module, data: MultiTaskData, lam: float, noise: float = 0.0, noise_from: int = 0,
            copies: int = NOISE_COPIES, seed: int = 0) -> nnx.Module:
    """Ridge readout of the multi-task ESN on teacher-forced states of every training window.

    The task enters as a one-hot appended to each input: inputs (S·D, W, 2 + S). With ``noise``,
    also on ``copies`` noisy copies of the windows (as the single-task ESN).
    """
    return set_linear(model, *ridge(*readout_states(model, "esn", data, noise, noise_from, copies, seed), lam))


def warm_start_esl(model: nnx.Module, data: MultiTaskData, lam: float, noise: float = 0.0, noise_from: int = 0,
                   copies: int = NOISE_COPIES, seed: int = 0) -> nnx.Module:
    """Fits the linear path of an ESL with ``readout.kind="linear+mlp"`` (in place) by ridge regression on its
    teacher-forced states. With ``zero_conditioner`` (the default) the conditioner's contribution is 0
    at init: the ESN of the ESL's own reservoir, driven by ``W_in u`` alone (task-blind); otherwise the
    states carry the randomly initialised conditioner's drive (random features of the image)."""
    return set_linear(model, *ridge(*readout_states(model, "esl", data, noise, noise_from, copies, seed), lam))


def refit_linear(model: nnx.Module, data: MultiTaskData, lam: float, noise: float = 0.0, noise_from: int = 0,
                 copies: int = NOISE_COPIES, seed: int = 0) -> nnx.Module:
    """Refits the linear path of a fine-tuned ``"linear+mlp"`` ESL (in place) on the states its current
    conditioner drives, with the MLP branch held:

        (W, b) = argmin  ‖X W + b − (Y − MLP(X))‖² + λ (‖W‖² + ‖b‖²)

    X the teacher-forced states and Y the chunk targets of :func:`readout_states` (the bias regularised as
    in :func:`~esl_mjx.models.esn.ridge`). At the warm start
    (MLP branch 0) it is :func:`warm_start_esl`; after BPTT of the conditioner it puts the frozen linear
    path back at its optimum for the drive BPTT has moved (a block step of variable projection).
    """
    xs, ys = readout_states(model, "esl", data, noise, noise_from, copies, seed)
    resid = np.asarray(ys, np.float64) - np.asarray(model.readout.mlp(xs), np.float64)
    return set_linear(model, *ridge(xs, resid, lam))


def refit_state(state, graphdef: nnx.GraphDef, fixed: nnx.State, cfg: MultiTaskConfig, data: MultiTaskData,
                lam: float):
    """``state`` (a :class:`~esl_mjx.learn.training.TrainState`) with its linear path refitted
    (:func:`refit_linear`, the run's training-data noise); the optimiser state is kept (the path is frozen)."""
    run = cfg.run
    model = nnx.merge(graphdef, state.trainable, fixed, copy=True)
    refit_linear(model, data, lam, run.data.input_noise, run.data.noise_from_window, seed=run.seed)
    return state._replace(trainable=nnx.split(model, nnx.Param, ...)[1])
