"""Table 1 (esl_mjx.report.table1, eval.table) and the per-shape layout from metrics.json files (synthetic runs)."""

import json

import numpy as np
import pytest

from esl_mjx.errors import RunFileError
from esl_mjx.report import table1 as table


def _runs(tmp_path, rows):
    dirs = []
    for i, (model, shape, seed, fr) in enumerate(rows):
        d = tmp_path / f"r{i}"
        d.mkdir()
        (d / "metrics.json").write_text(json.dumps(dict(model=model, shape=shape, seed=seed, frechet_mean=fr,
                                                        latency_ms=1.0 + i, device="cpu (2 cores)")))
        dirs.append(d)
    return table.collect(dirs)


def test_per_shape_rows_means_medians_and_wins(tmp_path):
    runs = _runs(tmp_path, [("esl", "Angle", 0, 1.0), ("esl", "Angle", 1, 3.0), ("esn", "Angle", 0, 0.5),
                            ("esl", "Worm", 0, 2.0), ("esn", "Worm", 0, 100.0), ("esl", "Line", 0, 4.0)])
    text = table.format_per_shape(runs)
    lines = {ln.split(" | ")[0].strip("| *"): ln for ln in text.splitlines()}
    assert "2.00 ± 1.00" in lines["Angle"] and lines["Angle"].endswith("| 2 |")  # ESL over 2 seeds; seeds column
    assert "| - |" in lines["Line"]  # no ESN run on Line
    esl_mean = np.mean([2.0, 2.0, 4.0])  # per-shape means, then over shapes
    assert f"{esl_mean:.2f} (3 shapes)" in lines["mean over shapes"]
    assert f"{np.mean([0.5, 100.0]):.2f} (2 shapes)" in lines["mean over shapes"]
    assert lines["median over shapes"].split(" | ")[1:3] == ["2.00", f"{np.median([0.5, 100.0]):.2f}"]
    assert lines["best on (shapes)"].split(" | ")[1:3] == ["2", "1"]  # ESL wins Worm and Line, ESN Angle


def test_table1_layout_beside_the_paper(tmp_path):
    runs = _runs(tmp_path, [("esl", "Sshape", 0, 1.5), ("esl", "Sshape", 1, 1.7), ("ff", "LShape", 0, 3.0)])
    text = table.format_table(runs)
    esl = next(ln for ln in text.splitlines() if ln.startswith("| Ours (ESL)"))
    assert "1.60 ± 0.10 (2.385)" in esl and "- (1.69)" in esl
    ff = next(ln for ln in text.splitlines() if ln.startswith("| FF |"))
    assert "3.00 (2.68)" in ff


def test_damaged_run_files_are_named_and_nothing_is_written(tmp_path):
    (d := tmp_path / "run").mkdir()
    full = dict(model="esl", shape="Sshape", seed=0, frechet_mean=1.0, latency_ms=1.0, device="cpu",
                noise_sweep={"0.0": 1.0}, jerk_mean=1.0, dtw_velocity_mean=1.0)
    (d / "metrics.json").write_text(json.dumps(full)[:40])  # cut
    with pytest.raises(RunFileError, match="metrics.json is not valid JSON"):
        table.table1_report([str(d)], tmp_path / "fig")
    (d / "metrics.json").write_text(json.dumps({"model": "esl"}))
    with pytest.raises(RunFileError, match=r"metrics.json lacks \['shape'"):
        table.collect([d])
    (d / "metrics.json").write_text(json.dumps(full))
    np.savez(d / "rollouts.npz", pred=np.zeros((7, 9, 2)), demo=np.zeros((7, 9, 2)))
    (d / "rollouts.npz").write_bytes((d / "rollouts.npz").read_bytes()[:100])  # cut
    with pytest.raises(RunFileError, match="rollouts.npz is not a readable .npz"):
        table.table1_report([str(d)], tmp_path / "fig")
    assert not (tmp_path / "fig").exists()  # the table is printed only once every file has been read


def test_plots_are_drawn_from_the_first_runs_rollouts(tmp_path):
    (d := tmp_path / "run").mkdir()
    (d / "metrics.json").write_text(json.dumps(dict(model="ff", shape="CShape", seed=0, frechet_mean=1.0,
                                                    latency_ms=1.0, device="cpu", noise_sweep={"0.0": 1.0, "1.0": 2.0},
                                                    jerk_mean=1.0, dtw_velocity_mean=1.0)))
    t = np.linspace(0, 1, 20)[:, None]
    np.savez(d / "rollouts.npz", pred=np.stack([np.hstack([t, t ** 2])] * 7), demo=np.stack([np.hstack([t, t])] * 7))
    rollouts = table.read_rollouts(table.collect([d]))
    np.testing.assert_array_equal(rollouts[("ff", "CShape")][1][:, 1], t[:, 0] ** 2)  # demo 0's prediction
    text, written = table.table1_report([str(d)], tmp_path / "fig")
    assert "| FF | - (3.7)" in text
    assert [f.name for f in written] == ["overlay_CShape.png", "robustness_CShape.png"]
    assert all(f.stat().st_size > 1000 for f in written)
