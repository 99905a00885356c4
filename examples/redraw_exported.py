"""Redraw a run's shape from its exported policy step, with jax, numpy and flatbuffers (no esl_mjx).

    python -m eval.export --run runs/esl_S --out runs/esl_S/policy.jaxexport
    python examples/redraw_exported.py --artifact runs/esl_S/policy.jaxexport --rollouts runs/esl_S/rollouts.npz

The artifact is ``points, state = step(position, state)``: position (B, 2) in LASA units,
points (B, stride, 2) the points executed before the next query, state a tuple of arrays that
starts at zeros (``docs/run_layout.md``, ``esl_mjx/learn/export.py``). Drawing is the closed
loop: from a demo's start, execute the points, feed the last one back, ``Q`` times, giving
``1 + Q * stride`` points. This script draws every demo of ``rollouts.npz`` from its start
for as many queries as the run's own drawings ``pred`` have, and prints the largest
difference from them. ``jax.export`` needs ``flatbuffers`` to read the file.

The redraw is bit for bit only for a run trained with ``ESL_MATVEC=gather`` (the kernel the
artifact holds), redrawn at the run's own batch with ``XLA_FLAGS=--xla_cpu_use_fusion_emitters=false``
set (``scripts/env.sh``; this script does not import esl_mjx, which sets it). Otherwise the float32
rounding differs and the closed loop carries it: within 1e-3 LASA units for the ESL and FF runs
measured on S, 0.10 for the ESN at another batch than its own (``docs/export.md``).
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np

__all__ = ["load", "redraw", "main"]


def load(path: str) -> jax.export.Exported:
    """The deserialised artifact."""
    with open(path, "rb") as f:
        return jax.export.deserialize(bytearray(f.read()))


def redraw(exported: jax.export.Exported, starts: np.ndarray, queries: int) -> np.ndarray:
    """Closed-loop drawings (D, 1 + queries * stride, 2) from ``starts`` (D, 2), ``batch`` demos per call.

    The artifact's batch is static: the last group is padded with copies of its first start.
    """
    batch = exported.in_avals[0].shape[0]
    zeros = tuple(np.zeros(a.shape, a.dtype) for a in exported.in_avals[1:])
    starts = np.asarray(starts, np.float32)
    out = []
    for g in range(0, len(starts), batch):
        group = starts[g : g + batch]
        pos = np.concatenate([group, np.repeat(group[:1], batch - len(group), axis=0)])
        state, drawn = zeros, [pos[:, None]]
        for _ in range(queries):
            points, state = exported.call(pos, state)
            drawn.append(np.asarray(points))
            pos = drawn[-1][:, -1]  # the last executed point is the next position
        out.append(np.concatenate(drawn, axis=1)[: len(group)])
    return np.concatenate(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--artifact", required=True, help="a file written by python -m eval.export")
    p.add_argument("--rollouts", required=True, help="the run's rollouts.npz (pred, demo)")
    args = p.parse_args(argv)
    exported = load(args.artifact)
    with np.load(args.rollouts) as r:
        pred, demo = r["pred"], r["demo"]
    stride = exported.out_avals[0].shape[1]
    drawn = redraw(exported, demo[:, 0], (pred.shape[1] - 1) // stride)
    print(f"{len(drawn)} drawings of {drawn.shape[1]} points on {jax.devices()[0].platform}: "
          f"max |redrawn - pred| = {np.abs(drawn - pred).max():.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
