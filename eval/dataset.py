"""Summary of the LASA dataset: ``python -m eval.dataset --out DIR``.

Writes ``DIR/lasa_summary.json`` (per shape: demos, points, dt, bounding box) and
``DIR/lasa_shapes.png`` (all 30 shapes, 7 demos each, in a grid), both atomically, and
prints the table.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from esl_mjx.run import atomic_write
from esl_mjx.data import lasa
from esl_mjx.errors import EslMjxError
from esl_mjx.run.cli import run_cli, writable_dir

__all__ = ["summarise", "plot_shapes", "main"]


def summarise(names=lasa.SHAPES) -> dict[str, dict]:
    """Per shape: number of demos, points per demo, dt and the bounding box of all demos."""
    out = {}
    for s in lasa.load_all(names):
        lo, hi = s.pos.reshape(-1, 2).min(0), s.pos.reshape(-1, 2).max(0)
        out[s.name] = {
            "demos": int(s.pos.shape[0]),
            "points": int(s.pos.shape[1]),
            "dt": s.dt,
            "bbox": {"xmin": float(lo[0]), "xmax": float(hi[0]), "ymin": float(lo[1]), "ymax": float(hi[1])},
        }
    return out


def plot_shapes(path, names=lasa.SHAPES, cols: int = 6) -> None:
    """Draws every demo of every shape in a grid; the start of each demo is a dot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 2.2 * rows))
    for ax in axes.flat:
        ax.set_axis_off()
    for ax, s in zip(axes.flat, lasa.load_all(names)):
        for demo in s.pos:
            ax.plot(demo[:, 0], demo[:, 1], lw=0.8)
            ax.plot(demo[0, 0], demo[0, 1], "k.", ms=3)
        ax.plot(0, 0, "r+", ms=6)  # every demo ends at the origin
        ax.set_title(s.name, fontsize=8)
        ax.set_aspect("equal")
    fig.tight_layout()
    with atomic_write.atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def _table(summary: dict[str, dict]) -> str:
    lines = [f"{'shape':<17}{'demos':>6}{'points':>7}{'dt':>10}   bbox (x, y)"]
    for name, r in summary.items():
        b = r["bbox"]
        lines.append(
            f"{name:<17}{r['demos']:>6}{r['points']:>7}{r['dt']:>10.6f}   "
            f"[{b['xmin']:7.2f}, {b['xmax']:7.2f}] × [{b['ymin']:7.2f}, {b['ymax']:7.2f}]"
        )
    return "\n".join(lines)


def _run(argv: list[str] | None) -> None:
    parser = argparse.ArgumentParser(prog="python -m eval.dataset", description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder (created if missing)")
    args = parser.parse_args(argv)
    out = writable_dir(args.out, "--out")
    summary = summarise()
    atomic_write.write_json(out / "lasa_summary.json", summary)
    plot_shapes(out / "lasa_shapes.png")
    print(_table(summary))
    print(f"wrote {out / 'lasa_summary.json'} and {out / 'lasa_shapes.png'}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_run, argv)


if __name__ == "__main__":
    sys.exit(main())
