"""Summary of the LASA dataset: per shape the demos, points, dt and bounding box, and a picture of all 30.

>>> s = summarise(["Sshape"])["Sshape"]
>>> s["demos"], s["points"], round(s["dt"], 6)
(7, 1000, 0.004622)
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from esl_mjx.data import lasa
from esl_mjx.run import atomic_write

__all__ = ["summarise", "plot_shapes", "format_summary", "write_summary"]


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


def format_summary(summary: dict[str, dict]) -> str:
    """The summary as a fixed-width text table, a row per shape."""
    lines = [f"{'shape':<17}{'demos':>6}{'points':>7}{'dt':>10}   bbox (x, y)"]
    for name, r in summary.items():
        b = r["bbox"]
        lines.append(
            f"{name:<17}{r['demos']:>6}{r['points']:>7}{r['dt']:>10.6f}   "
            f"[{b['xmin']:7.2f}, {b['xmax']:7.2f}] × [{b['ymin']:7.2f}, {b['ymax']:7.2f}]"
        )
    return "\n".join(lines)


def write_summary(out: str | os.PathLike) -> tuple[dict[str, dict], list[pathlib.Path]]:
    """Writes ``out/lasa_summary.json`` (:func:`summarise` of all 30 shapes) and ``out/lasa_shapes.png``
    (:func:`plot_shapes`), both atomically; returns the summary and the two paths."""
    from esl_mjx.run.cli import writable_dir

    out = writable_dir(str(out), "--out")
    summary = summarise()
    atomic_write.write_json(out / "lasa_summary.json", summary)
    plot_shapes(out / "lasa_shapes.png")
    return summary, [out / "lasa_summary.json", out / "lasa_shapes.png"]
