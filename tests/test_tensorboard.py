"""TensorBoard scalars (esl_mjx.run.tensorboard.ScalarLog) of the LASA pipeline, read back with a protobuf-free
reader of the event files: every step once (resume included), lr against the schedule's formula, clip flags
against clipped_steps.json, the final Fréchet against metrics.json."""

import json
import pathlib
import struct

import jax.numpy as jnp
import numpy as np

from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.pipeline import train_and_evaluate
from esl_mjx.run.tensorboard import ScalarLog

TINY = dict(hidden=8, checkpoint_every=2, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
            optimiser=OptimiserConfig(steps=4),
            evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1, start_radii=()))


def _varint(b: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        byte = b[i]
        value |= (byte & 0x7F) << shift
        i, shift = i + 1, shift + 7
        if byte < 0x80:
            return value, i


def _fields(b: bytes):
    """(field number, wire type, value) of a protobuf message: varint, 64-bit, bytes, 32-bit."""
    i = 0
    while i < len(b):
        key, i = _varint(b, i)
        num, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _varint(b, i)
        elif wire == 1:
            v, i = b[i:i + 8], i + 8
        elif wire == 2:
            n, i = _varint(b, i)
            v, i = b[i:i + n], i + n
        elif wire == 5:
            v, i = b[i:i + 4], i + 4
        else:
            raise ValueError(f"wire type {wire}")
        yield num, wire, v


def read_scalars(tb_dir: pathlib.Path) -> dict[str, list[tuple[int, float]]]:
    """{tag: [(step, value)]} of every event file: TFRecord framing (length, crc, data, crc), then
    Event {2: step, 5: Summary {1: Value {1: tag, 2: simple_value}}} (tensorflow/core/util/event.proto)."""
    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(tb_dir.glob("events.out.tfevents.*")):
        data, i = path.read_bytes(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])
            event, i = data[i + 12:i + 12 + n], i + 12 + n + 4
            step, values = 0, []
            for num, _, v in _fields(event):
                if num == 2:
                    step = v
                elif num == 5:
                    for vnum, _, value in _fields(v):
                        if vnum == 1:
                            f = dict((k, x) for k, _, x in _fields(value))
                            values.append((f[1].decode(), struct.unpack("<f", f[2])[0]))
            for tag, value in values:
                out.setdefault(tag, []).append((step, value))
    return {k: sorted(v) for k, v in out.items()}


def test_scalar_log_buffers_device_scalars_until_flush(tmp_path):
    log = ScalarLog(tmp_path)
    log.add(1, {"loss": jnp.float32(0.5), "clipped": jnp.bool_(True)})
    log.add(2, {"loss": jnp.float32(0.25), "clipped": jnp.bool_(False)})
    assert read_scalars(tmp_path / "tb") == {}  # nothing written before flush
    log.flush()
    log.write(3, {"frechet_mean": 1.5}, prefix="eval")
    log.close()
    assert read_scalars(tmp_path / "tb") == {"train/loss": [(1, 0.5), (2, 0.25)], "train/clipped": [(1, 1.0), (2, 0.0)],
                                             "eval/frechet_mean": [(3, 1.5)]}
    try:  # an error mid-training: the steps after the last flush are redone on resume, so not logged now
        with ScalarLog(tmp_path / "killed") as killed:
            killed.write(1, {"loss": 1.0})
            killed.add(2, {"loss": 2.0})
            raise RuntimeError("killed")
    except RuntimeError:
        pass
    assert read_scalars(tmp_path / "killed" / "tb") == {"train/loss": [(1, 1.0)]}


def test_lasa_run_logs_every_step_once_with_the_expected_values(tmp_path):
    cfg = RunConfig(model="esl", shape="LShape", **TINY)
    wd = tmp_path / "run"
    train_and_evaluate(cfg, wd, progress=False)
    m = train_and_evaluate(RunConfig(model="esl", shape="LShape", **(TINY | dict(optimiser=OptimiserConfig(steps=6)))),
                           wd, progress=False)
    tags = read_scalars(wd / "tb")
    assert {"train/loss", "train/lr", "train/grad_norm", "train/clipped", "eval/frechet_mean"} <= set(tags)
    for name in ("train/loss", "train/lr", "train/grad_norm", "train/clipped"):
        assert [s for s, _ in tags[name]] == [1, 2, 3, 4, 5, 6], name  # resumed at 4: each step once
    # lr of update i (logged at i + 1): the linear warmup lr_init -> lr_peak over warmup_steps (10 > 6 steps)
    i = np.arange(6)
    expect_lr = cfg.optimiser.lr_init + (cfg.optimiser.lr_peak - cfg.optimiser.lr_init) * i / cfg.optimiser.warmup_steps
    np.testing.assert_allclose([v for _, v in tags["train/lr"]], expect_lr, rtol=1e-5)  # float32 schedule
    clipped = json.loads((wd / "clipped_steps.json").read_text())["clipped"]
    assert [v for _, v in tags["train/clipped"]] == [float(c) for c in clipped]
    norms = np.array([v for _, v in tags["train/grad_norm"]])
    assert np.isfinite(norms).all() and (norms > 0).all()
    assert [float(n > cfg.optimiser.clip_norm) for n in norms] == [float(c) for c in clipped]
    assert all(np.isfinite(v) and v > 0 for _, v in tags["train/loss"])
    assert [s for s, _ in tags["eval/frechet_mean"]] == [4, 6]
    np.testing.assert_allclose(tags["eval/frechet_mean"][-1][1], m["frechet_mean"], rtol=1e-6)
