"""Fault injection: SIGKILL training and output writers, resume, compare; damaged checkpoints.

The runs are the tiny workers of ``bench/reliability_runs.py`` (64 reservoir nodes, frequent
checkpoints) started as subprocesses; ``python -m bench.reliability`` runs more kills and
writes docs/reliability.md.
"""

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bench import reliability_runs as rel
from bench.reliability_report import render
from esl_mjx.run.fault_injection import same_metrics

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lasa_ref(tmp_path_factory):
    """An uninterrupted tiny train.lasa run, in this process (the resumed ones run in others)."""
    wd = tmp_path_factory.mktemp("lasa") / "ref"
    return wd, rel.run_worker("lasa", str(wd), progress=False)


@pytest.fixture(scope="module")
def sim_ref(tmp_path_factory):
    wd = tmp_path_factory.mktemp("sim") / "ref"
    return wd, rel.run_worker("sim", str(wd), progress=False)


def _check_records(kind, out):
    assert out["records"], "no kill happened"
    for r in out["records"]:
        if r["lost"] is not None:
            assert r["lost"] <= rel.CKPT_EVERY[kind], r


def test_lasa_killed_twice_resumes_to_bitwise_same_metrics(lasa_ref, tmp_path):
    ref_wd, ref = lasa_ref
    wd = tmp_path / "run"
    out = rel.kill_and_resume("lasa", wd, [("ckpt", 10), ("delay", 6.0)])
    _check_records("lasa", out)
    first = out["records"][0]
    assert first["killed"] and first["resume_from"] >= 10  # killed mid-training, resumed past step 10
    same, worst = same_metrics(ref, out["metrics"])
    assert same and worst == 0.0, worst  # bitwise, CPU
    assert out["metrics"]["steps"] == rel.STEPS["lasa"]
    with np.load(ref_wd / "rollouts.npz") as a, np.load(wd / "rollouts.npz") as b:
        np.testing.assert_array_equal(a["pred"], b["pred"])


def test_sim_killed_resumes_to_same_metrics(sim_ref, tmp_path):
    _, ref = sim_ref
    out = rel.kill_and_resume("sim", tmp_path / "run", [("ckpt", 4)])
    _check_records("sim", out)
    assert out["records"][0]["killed"] and out["records"][0]["resume_from"] >= 4
    same, worst = same_metrics(ref, out["metrics"], rtol=1e-5)
    assert same, worst
    # the loss history spans the whole run (steps before the kill come from train_history.json)
    assert len(out["metrics"]["loss_history"]) == rel.STEPS["sim"]
    np.testing.assert_allclose(out["metrics"]["loss_history"], ref["loss_history"], rtol=1e-5)


def _damage_and_copy(ref_wd, dst, kind, how):
    shutil.copytree(ref_wd, dst)
    for name in ("metrics.json", "sim_metrics.json", "rollouts.npz"):  # sim_metrics.json: the sim's old name
        (dst / name).unlink(missing_ok=True)
    return rel.corrupt(kind, dst, how)


@pytest.mark.parametrize("how", ["truncate", "delete"])
def test_sim_damaged_latest_checkpoint_falls_back_to_previous(sim_ref, tmp_path, capfd, how):
    ref_wd, ref = sim_ref
    wd = tmp_path / "dmg"
    step = _damage_and_copy(ref_wd, wd, "sim", how)
    m = rel.run_worker("sim", str(wd), progress=False)
    err = capfd.readouterr().err
    assert f"checkpoint {step} is unreadable" in err
    assert (wd / "corrupt_checkpoints" / str(step)).is_dir()
    assert len(m["loss_history"]) == rel.STEPS["sim"]  # whole history, the last interval redone
    assert same_metrics(ref, m, rtol=1e-5)[0]
    assert rel.ckpt_steps("sim", wd)[-1] == rel.STEPS["sim"]


def test_multitask_damaged_latest_checkpoint_falls_back(tmp_path, capfd):
    from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReservoirConfig, RunConfig
    from esl_mjx.multitask.config import MultiTaskConfig
    from esl_mjx.multitask.pipeline import train_and_evaluate

    run = RunConfig(model="ff", shape="CShape", checkpoint_every=2, hidden=8,
                    optimiser=OptimiserConfig(steps=4, decay_steps=1),
                    evaluation=EvaluationConfig(noise_scales=(0.0,), latency_repeats=1, push_radii=(5.0,), push_angles=2),
                    reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
    cfg = MultiTaskConfig(shapes=("C", "L"), run=run, heldout=False, d_model=16, heads=2, depth=1, widths=(4, 8),
                          image_size=16)
    ref = train_and_evaluate(cfg, tmp_path / "ref", log=lambda *a: None)
    shutil.copytree(tmp_path / "ref", tmp_path / "dmg")
    step = rel.corrupt("multi", tmp_path / "dmg", "truncate")
    logs = []
    m = train_and_evaluate(cfg, tmp_path / "dmg", log=logs.append)
    assert step == 4 and "checkpoint 4 is unreadable" in capfd.readouterr().err
    assert "resumed from step 2" in logs
    assert (tmp_path / "dmg" / "corrupt_checkpoints" / "4").is_dir() and rel.ckpt_steps("multi", tmp_path / "dmg") == [2, 4]
    assert same_metrics(ref, m)[0]


def test_lasa_damaged_latest_checkpoint_falls_back(lasa_ref, tmp_path, capfd):
    ref_wd, ref = lasa_ref
    wd = tmp_path / "dmg"
    step = _damage_and_copy(ref_wd, wd, "lasa", "truncate")
    m = rel.run_worker("lasa", str(wd), progress=False)
    assert f"checkpoint {step} is unreadable" in capfd.readouterr().err
    assert (wd / "corrupt_checkpoints" / str(step)).is_dir()
    assert same_metrics(ref, m)[0]


def test_killed_dataset_writer_leaves_no_partial_file(tmp_path):
    """eval.dataset killed while writing: files under final names are complete or absent."""
    from PIL import Image

    out = tmp_path / "ds"
    p = subprocess.Popen([sys.executable, "-m", "eval.dataset", "--out", str(out)], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    while not (out / "lasa_summary.json").exists() and p.poll() is None and time.monotonic() - t0 < 60:
        time.sleep(0.005)
    p.send_signal(signal.SIGKILL)  # in the PNG's rendering (or after, if it was quicker)
    p.wait()
    json.loads((out / "lasa_summary.json").read_text())  # complete
    png = out / "lasa_shapes.png"
    if png.exists():
        Image.open(png).load()
    assert not any(f.name.startswith("lasa_shapes.png") and f.name != "lasa_shapes.png" for f in out.iterdir()
                   if not f.name.startswith("."))


def test_killed_render_leaves_no_partial_video(tmp_path):
    """eval.render --qpos killed while encoding: no mp4 under the final name."""
    import robots

    q = np.asarray(robots.HOME_QPOS, np.float64)[None, :] + 0.05 * np.sin(np.linspace(0, 3, 400))[:, None]
    npz = tmp_path / "q.npz"
    np.savez(npz, qpos=q[None, None])
    out = tmp_path / "v.mp4"
    p = subprocess.Popen([sys.executable, "-m", "eval.render", "--qpos", str(npz), "--out", str(out), "--width", "64",
                          "--height", "48", "--every", "1"], cwd=ROOT, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, env={**os.environ})
    t0 = time.monotonic()
    while p.poll() is None and time.monotonic() - t0 < 120:
        tmps = [f for f in tmp_path.iterdir() if f.name.startswith(".v.mp4.tmp.")]
        if tmps and tmps[0].stat().st_size > 0:
            break
        time.sleep(0.01)
    assert p.poll() is None, "render finished before it could be killed"
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert not out.exists()


def _record(kills, damage, writers):
    return {"command": "python -m bench.reliability --kills 1 --seed 0", "date": "2026-12-17", "machine": "2-core CPU",
            "kills": kills, "damage": damage, "writers": writers}


def test_report_is_printed_from_its_record():
    # Hand-written record: each verdict, the summary counts, a damage outcome of each kind.
    kill = dict(run="lasa", fault="SIGKILL at 1 s", killed=True, reached=12, resume_from=10, lost=2, ckpt_every=5,
                same_metrics=True, worst_difference=0.0)
    kills = [kill, kill | {"run": "sim", "worst_difference": 3e-7, "lost": None, "reached": None},
             kill | {"lost": 9, "same_metrics": False, "worst_difference": 0.5, "killed": False}]
    damage = [dict(run="sim", damage="truncate", step=8, rc=0, warning="warning: checkpoint 8 is unreadable", lost=2,
                   last_stderr_line=""),
              dict(run="multi", damage="delete", step=20, rc=1, warning=None, lost=5, last_stderr_line="KeyError: 'x'")]
    md = render(_record(kills, damage, [dict(delay=1.5, rc=0, files=["a.png"], partial=[])]))
    rows = [ln for ln in md.splitlines() if ln.startswith("| lasa") or ln.startswith("| sim") or ln.startswith("| multi")]
    assert rows[0] == "| lasa | SIGKILL at 1 s | yes | 12 | 10 | 2 | 5 | bitwise equal |"
    assert rows[1] == "| sim | SIGKILL at 1 s | yes | - | 10 | - | 5 | equal to 3.0e-07 |"
    assert rows[2] == "| lasa | SIGKILL at 1 s | no (had finished) | 12 | 10 | 9 | 5 | DIFFERENT (5.0e-01) |"
    assert "3 kills: 2 lost at most one checkpoint interval, 2 ended with the uninterrupted run's metrics." in md
    assert rows[3].startswith("| sim | truncate the largest file of checkpoint 8 | reported (`warning: checkpoint 8")
    assert rows[3].endswith("lost 2 steps |")
    assert rows[4] == "| multi | delete the largest file of checkpoint 20 | **not handled**: exit 1, traceback (`KeyError: 'x'`) |"
    assert "| 1.5 | 0 | a.png | none |" in md


def test_committed_report_is_the_one_its_record_prints():
    # docs/reliability.md is printed from docs/data/reliability.json, not edited by hand.
    root = rel.ROOT
    record = json.loads((root / "docs" / "data" / "reliability.json").read_text())
    assert (root / "docs" / "reliability.md").read_text() == render(record)
