"""The worst-fold figure reads held-out fold runs, refuses others, and draws each drawing it read."""

import json

import numpy as np
import pytest

from esl_mjx.errors import RunFileError
from esl_mjx.report.worst_folds import plot_worst_folds, read_fold_runs


def _run(d, model, shape, protocol="heldout", fold=3):
    d.mkdir(parents=True)
    (d / "metrics.json").write_text(json.dumps({"model": model, "shape": shape, "fold": fold, "seed": 0,
                                                "protocol": protocol, "frechet_mean": 1.5}))
    t = np.linspace(0, 1, 50)
    np.savez(d / "rollouts.npz", pred=np.stack([t, t ** 2], -1)[None], demo=np.stack([t, t], -1)[None])
    return d


def test_reads_and_draws_fold_runs(tmp_path):
    dirs = [_run(tmp_path / f"{m}_{s}", m, s) for m in ("esl", "ff") for s in ("Sshape", "CShape")]
    runs = read_fold_runs(dirs)
    assert [(r["model"], r["shape"]) for r in runs] == [("esl", "Sshape"), ("esl", "CShape"), ("ff", "Sshape"),
                                                          ("ff", "CShape")]
    np.testing.assert_allclose(runs[0]["pred"][:, 1], np.linspace(0, 1, 50) ** 2)
    out = plot_worst_folds(runs, tmp_path / "fig" / "w.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000


def test_refuses_a_run_of_the_train_protocol(tmp_path):
    d = _run(tmp_path / "t", "esl", "Sshape", protocol="train", fold=None)
    with pytest.raises(RunFileError, match="not a single held-out fold"):
        read_fold_runs([d])
