"""How closely an exported policy redraws its run (``python -m eval.export_check``).

Each run is exported (:func:`esl_mjx.learn.export.export_run`, CPU only) at a batch into a temporary
file and redrawn by a given ``redraw`` (the CLI passes ``examples/redraw_exported.py``'s, the
standalone script a user runs): every scored demo from its start, as many queries as the run's own
drawings (``rollouts.npz``'s ``pred``) have. A record keeps ``max |redrawn - pred|`` (LASA units) with
the run's model, protocol, fold and the device and JAX version that redrew it. The artifact holds the
gather kernel: a run drawn with it (``ESL_MATVEC=gather``) can be matched bit for bit, at the batch
whose rounding it shares.
"""

from __future__ import annotations

import pathlib
import tempfile
from typing import Callable

import jax
import numpy as np

from esl_mjx.learn.run_dir import read_policy_config
from esl_mjx.learn.export import export_run

__all__ = ["check_run", "format_table"]


def check_run(run_dir: str | pathlib.Path, batch: int, load: Callable, redraw: Callable) -> dict:
    """One record: ``run_dir`` exported at ``batch``, read back by ``load(path)``, drawn by
    ``redraw(exported, starts, queries)`` and compared with the run's own drawings."""
    run_dir = pathlib.Path(run_dir)
    cfg = read_policy_config(run_dir)
    with tempfile.TemporaryDirectory() as tmp:
        art = pathlib.Path(tmp) / "policy.jaxexport"
        export_run(run_dir, art, batch, ("cpu",))
        exported = load(str(art))
    with np.load(run_dir / "rollouts.npz") as r:
        pred, demo = r["pred"], r["demo"]
    stride = exported.out_avals[0].shape[1]
    drawn = redraw(exported, demo[:, 0], (pred.shape[1] - 1) // stride)
    return dict(run=run_dir.name, model=cfg.model, shape=cfg.shape, protocol=cfg.protocol, fold=cfg.fold, batch=batch,
                drawings=int(len(drawn)), max_diff=float(np.abs(drawn - pred).max()),
                device=jax.devices()[0].platform, jax=jax.__version__)


def format_table(records: list[dict]) -> str:
    """Markdown, one row per record.

    >>> print(format_table([dict(run="r", model="esl", shape="Sshape", protocol="train", fold=None, batch=7,
    ...                          drawings=7, max_diff=0.0, device="cpu", jax="0.10.2")]))
    | run | model | shape | protocol | fold | batch | drawings | max abs difference (LASA units) | device, jax |
    |---|---|---|---|---|---|---|---|---|
    | r | esl | Sshape | train | - | 7 | 7 | 0 | cpu, 0.10.2 |
    """
    lines = ["| run | model | shape | protocol | fold | batch | drawings | max abs difference (LASA units) | device, jax |",
             "|---" * 9 + "|"]
    for r in records:
        fold = "-" if r["fold"] is None else r["fold"]
        lines.append(f"| {r['run']} | {r['model']} | {r['shape']} | {r['protocol']} | {fold} | {r['batch']} | "
                     f"{r['drawings']} | {r['max_diff']:.2g} | {r['device']}, {r['jax']} |")
    return "\n".join(lines)
