"""Every CLI refuses bad input before compute: exit 2, one line on stderr naming the value, no traceback.

All commands run in a module fixture, each in its own process forked from one that has imported
the heavy third-party libraries once (``tests/cli_forkserver.py``, three at a time): the suite pays
JAX's and Flax's import once instead of once per command.
"""

import json
import os
import pathlib
import subprocess
import sys
import types

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAD_DIR = "/proc/esl_mjx_forbidden/run"  # cannot be created, even as root

# (id, module, argv, needle in the one stderr line, argparse usage error?)
CASES = [
    ("lasa-model", "train.lasa", ["--model", "bogus", "--shape", "S", "--workdir", "{tmp}/a"], "bogus", True),
    ("lasa-shape", "train.lasa", ["--model", "esl", "--shape", "Zzz", "--workdir", "{tmp}/a"], "Zzz", False),
    ("lasa-workdir", "train.lasa", ["--model", "esl", "--shape", "S", "--workdir", BAD_DIR], BAD_DIR, False),
    ("lasa-steps", "train.lasa", ["--model", "esl", "--shape", "S", "--workdir", "{tmp}/a", "--steps", "-3"],
     "-3", False),
    ("lasa-other-run", "train.lasa", ["--model", "esl", "--shape", "S", "--workdir", "{tmp}/other_lasa",
                                      "--steps", "0", "--no-progress"], "another config", False),
    ("lasa-protocol", "train.lasa", ["--model", "ff", "--shape", "S", "--workdir", "{tmp}/p", "--protocol", "loo"],
     "protocol='loo'", False),
    ("lasa-fold-range", "train.lasa", ["--model", "ff", "--shape", "S", "--workdir", "{tmp}/p", "--protocol",
                                       "heldout", "--fold", "7"], "fold=7", False),
    ("lasa-fold-train", "train.lasa", ["--model", "ff", "--shape", "S", "--workdir", "{tmp}/p", "--fold", "2"],
     "fold=2: a fold needs protocol 'heldout'", False),
    ("sweep-variant", "train.sweep", ["--variants", "bogus", "--workdir", "{tmp}/w"], "bogus", False),
    ("multi-shapes", "train.lasa_multi", ["--model", "esl", "--shapes", "Zzz", "--workdir", "{tmp}/m"], "Zzz", False),
    ("multi-workdir", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", BAD_DIR], BAD_DIR, False),
    ("multi-steps", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", "{tmp}/m", "--steps", "-1"],
     "-1", False),
    ("multi-protocol", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", "{tmp}/mp", "--protocol",
                                            "loo"], "protocol='loo'", False),
    ("multi-fold-range", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", "{tmp}/mp",
                                              "--protocol", "heldout", "--fold", "7"], "fold=7", False),
    ("multi-fold-train", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", "{tmp}/mp", "--fold",
                                              "2"], "fold=2: a fold needs protocol 'heldout'", False),
    ("sim-mode", "train.sim", ["--shape", "S", "--mode", "bogus", "--workdir", "{tmp}/s"], "bogus", True),
    ("sim-noise-nan", "train.sim", ["--shape", "S", "--mode", "end_to_end", "--noise", "nan", "--workdir", "{tmp}/s"],
     "nan", False),
    ("sim-noise-neg", "train.sim", ["--shape", "S", "--mode", "end_to_end", "--noise", "-0.1", "--workdir",
                                    "{tmp}/s"], "-0.1", False),
    ("sim-model", "train.sim", ["--shape", "S", "--mode", "end_to_end", "--model", "bogus", "--workdir", "{tmp}/s"],
     "bogus", False),
    ("sim-shape", "train.sim", ["--shape", "Zzz", "--mode", "end_to_end", "--workdir", "{tmp}/s"], "Zzz", False),
    ("sim-batch", "train.sim", ["--shape", "S", "--mode", "end_to_end", "--batch", "0", "--workdir", "{tmp}/s"],
     "batch", False),
    ("sim-workdir", "train.sim", ["--shape", "S", "--mode", "end_to_end", "--workdir", BAD_DIR], BAD_DIR, False),
    ("sim-other-run", "train.sim", ["--shape", "S", "--mode", "end_to_end", "--batch", "4",
                                    "--workdir", "{tmp}/other_sim"], "batch=8", False),
    ("story-noise", "train.story", ["--noise", "nan", "--workdir", "{tmp}/st"], "nan", False),
    ("story-shape", "train.story", ["--shape", "Zzz", "--workdir", "{tmp}/st"], "Zzz", False),
    ("story-nodes", "train.story", ["--nodes", "1", "--workdir", "{tmp}/st"], "1", False),
    ("dataset-out", "eval.dataset", ["--out", BAD_DIR], BAD_DIR, False),
    ("table-runs", "eval.table", ["--runs", "/nonexistent/run"], "/nonexistent/run", False),
    ("eval-subcommand", "eval", ["tables", "--runs", "/nonexistent/run"], "'tables'", False),
    ("eval-table-runs", "eval", ["table", "--runs", "/nonexistent/run"], "/nonexistent/run", False),
    ("table-multi-gather-empty", "eval.table_multi", ["--gather", "{tmp}/empty_gather", "--json", "{tmp}/g.json"],
     "empty_gather' holds no finished run", False),
    ("multi-val-demos", "train.lasa_multi", ["--model", "esl", "--shapes", "S", "--workdir", "{tmp}/mv", "--protocol",
                                             "heldout", "--fold", "0", "--val-demos", "6"], "val_demos=6", False),
    ("multi-legacy-both", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", "{tmp}/ml",
                                               "--legacy-heldout", "--no-heldout"], "not allowed with", True),
    ("multi-bptt-lrs-ff", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", "{tmp}/mv",
                                               "--bptt-lrs", "1e-4"], "model='ff'", False),
    ("recipe-compare-disjoint", "studies.bptt_recipe",
     ["compare", "--default", "docs/data/multitask/heldout_paper_esl_folds1245_seed0_cpu.json", "--variant",
      "docs/data/multitask/heldout_paper_esl_val2_folds036_seed0_cpu.json"], "no held-out esl fold in both", False),
    ("score-sensitivity-run", "studies.bptt_recipe", ["score-sensitivity", "--run", "/nonexistent/esl", "--json",
                                                      "{tmp}/ss.json"], "/nonexistent/esl", False),
    ("step-probe-opt", "studies.bptt_recipe", ["step-probe", "--run", "/nonexistent/esl", "--opt", "adam:-1", "--json",
                                               "{tmp}/sp.json"], "adam:-1", False),
    ("program-sigma", "studies", ["arm", "program", "--out", "{tmp}/prog", "--sigma", "0.01,0"], "must be increasing",
     False),
    ("program-segment", "studies", ["arm", "program", "--out", "{tmp}/prog", "--e2e-points", "1001"],
     "--e2e-points 1001: must be 2..1000", False),
    ("program-seeds", "studies", ["arm", "program", "--out", "{tmp}/prog", "--seeds", "0,0"], "listed twice", False),
    ("program-arms", "studies", ["arm", "program", "--out", "{tmp}/prog", "--e2e-arms", "0"],
     "e2e arms 0 is not a positive multiple", False),
    ("program-lr-scale", "studies", ["arm", "program", "--out", "{tmp}/prog", "--e2e-lr-scale", "readout=0.1"],
     "'readout' is not a trained module (embed)", False),
    ("program-e2e-init", "studies", ["arm", "program", "--out", "{tmp}/prog", "--e2e-init", "ff"],
     "--e2e-init 'ff': must be kinematic or noise_control", False),
    ("program-timestep", "studies", ["arm", "program", "--out", "{tmp}/prog", "--e2e-timestep", "0.003"],
     "--e2e-timestep 0.003: ", False),
    ("program-kinematic", "studies", ["arm", "program", "--out", "{tmp}/prog", "--kinematic", "ff"],
     "--kinematic 'ff': not an ESL variant", False),
    ("fit-time-kinematic", "studies", ["arm", "fit-time", "--kinematic", "bogus"], "kinematic 'bogus'", False),
    ("fit-time-seed", "studies", ["arm", "fit-time", "--seed", "-1"], "seed=-1", False),
    ("fit-time-shape", "studies", ["arm", "fit-time", "--shape", "Zzz"], "Zzz", False),
    ("fit-time-seeds", "studies", ["arm", "fit-time", "--seeds", "1,x"], "--seeds '1,x'", False),
    ("fit-time-width", "studies", ["arm", "fit-time", "--common-width"], "--common-width needs --seeds", False),
    ("study-unknown", "studies", ["bogus"], "unknown command 'bogus'", False),
    ("study-command-unknown", "studies", ["arm", "bogus"], "unknown command 'bogus'", False),
    ("floor-shapes", "studies", ["heldout_floor", "--shapes", "Zzz", "--out", "{tmp}/floor.json"], "Zzz", False),
    ("recovery-shape", "studies", ["recovery", "run", "--shape", "Zzz", "--out", "{tmp}/rec/S.json"], "Zzz", False),
    ("recovery-folds", "studies", ["recovery", "run", "--shape", "S", "--folds", "7", "--out", "{tmp}/rec/S.json"],
     "'7'", False),
    ("recovery-report", "studies", ["recovery", "report", "/nonexistent/r.json"], "/nonexistent/r.json", False),
    ("recovery-recipes", "studies", ["recovery", "run", "--shape", "S", "--recipes", "esl_cv,bogus", "--out",
                                     "{tmp}/rec/S.json"], "'bogus'", False),
    ("table-multi-runs", "eval.table_multi", ["--runs", "/nonexistent/multi"], "/nonexistent/multi", False),
    ("evalsim-runs", "eval.sim", ["--runs", "/nonexistent/r", "--shape", "S", "--workdir", "{tmp}/e"],
     "/nonexistent/r", False),
    ("evalsim-noise", "eval.sim", ["--runs", "/nonexistent/r", "--shape", "S", "--noise", "nan", "--workdir",
                                   "{tmp}/e"], "nan", False),
    ("replay-noise", "eval.sim_replay", ["--shape", "S", "--noise", "-1", "--workdir", "{tmp}/r"], "-1", False),
    ("replay-noise-on", "eval.sim_replay", ["--shape", "S", "--noise-on", "bogus", "--workdir", "{tmp}/r"],
     "bogus", False),
    ("replay-demo", "eval.sim_replay", ["--shape", "S", "--demo", "9", "--workdir", "{tmp}/r"], "9", False),
    ("render-qpos", "eval.render", ["--qpos", "/nonexistent.npz", "--out", "{tmp}/x.mp4"], "/nonexistent.npz",
     False),
    ("render-width", "eval.render", ["--qpos", "{tmp}/q.npz", "--out", "{tmp}/x.mp4", "--width", "15"], "15", False),
    ("templates-name", "eval.templates", ["--templates", "median", "--out", "{tmp}/tpl.json"], "'median'", False),
    ("templates-folds", "eval.templates", ["--folds", "0,7", "--out", "{tmp}/tpl.json"], "0,7", False),
    ("policy-run", "eval.policy", ["--run", "/nonexistent/run"], "/nonexistent/run", False),
    ("policy-noise", "eval.policy", ["--run", "{tmp}/x", "--noise", "nan"], "nan", False),
    ("bench-compile-ahead", "bench.compile_ahead", ["--rounds", "0"], "--rounds 0: must be >= 1", False),
    ("bench-native-batched", "bench.native_batched", ["--steps", "0"], "--steps 0", False),
    ("bench-native-batched-show", "bench.native_batched", ["--show", "{tmp}/missing.json"], "missing.json", False),
    ("bench-hugepages-rounds", "bench.hugepages", ["step", "--rounds", "0", "--json", "{tmp}/hp.json"], "--rounds 0",
     False),
    ("bench-hugepages-show", "bench.hugepages", ["--show", "{tmp}/missing.json"], "missing.json", False),
    ("bench-hugepages-sides", "bench.hugepages", ["default", "--sides", "on,bogus", "--workdir", "{tmp}/hpd", "--json",
                                                  "{tmp}/hpd.json"], "--sides 'on,bogus'", False),
    ("arm-feedback-gains", "studies", ["arm", "feedback", "--runs", "{tmp}", "--out", "{tmp}/fb.json", "--gains", "1.5"],
     "--gains must be in (0, 1]", False),
    ("arm-feedback-show", "studies", ["arm", "feedback", "--show", "{tmp}/missing.json"], "missing.json", False),
    ("bench-compile-ahead-show", "bench.compile_ahead", ["--show", "{tmp}/missing.json"], "not a bench.compile_ahead record",
     False),
    ("bench-latency", "bench.latency", ["--nodes", "-5"], "-5", False),
    ("bench-latency-multi", "bench.latency_multi", ["--shapes", "Zzz"], "Zzz", False),
    ("bench-sim", "bench.sim", ["--batches", "0,x"], "0,x", False),
    ("bench-sim-noise", "bench.sim", ["--noise", "nan", "--quick"], "nan", False),
    ("bench-sim-grad", "bench.sim_grad", ["--batch", "0"], "batch", False),
    ("bench-train-step", "bench.train_step", ["--steps", "0"], "0", False),
    ("bench-matvec", "bench.matvec", ["--batch", "0"], "0", False),
    ("bench-ridge", "bench.ridge", ["--rows", "0"], "0", False),
    ("bench-ridge-lambdas", "bench.ridge_lambdas", ["--lams", "0"], "--lams must be >= 1", False),
    ("bench-latency-unroll", "bench.latency", ["--unroll", "0"], "0", True),
    ("bench-metrics", "bench.metrics", ["--repeats", "-1"], "-1", False),
    ("bench-run", "bench.run", ["--only", "bogus"], "bogus", False),
    ("bench-reliability", "bench.reliability", ["--kills", "0"], "0", True),
    ("bench-reliability-from", "bench.reliability", ["--from", "{tmp}/garbage_run/config.json", "--out",
                                                     "{tmp}/rel.md"], "garbage_run/config.json", False),
    # damaged run files: a typed error naming the file, nothing written (NOT_WRITTEN)
    ("lasa-cut-config", "train.lasa", ["--model", "ff", "--shape", "S", "--workdir", "{tmp}/cut_lasa", "--steps", "0",
                                       "--no-progress"], "cut_lasa/config.json is not valid JSON", False),
    ("table-cut-metrics", "eval.table", ["--runs", "{tmp}/cut_metrics", "--out", "{tmp}/fig_m"],
     "cut_metrics/metrics.json is not valid JSON", False),
    ("table-cut-rollouts", "eval.table", ["--runs", "{tmp}/cut_rollouts", "--out", "{tmp}/fig_r"],
     "cut_rollouts/rollouts.npz is not a readable .npz", False),
    ("render-garbage-config", "eval.render", ["--run", "{tmp}/garbage_run", "--shape", "S", "--png", "{tmp}/g.png"],
     "garbage_run/config.json is not valid JSON", False),
    ("render-cut-qpos", "eval.render", ["--qpos", "{tmp}/cut.npz", "--out", "{tmp}/c.mp4"], "cut.npz", False),
    ("policy-garbage-config", "eval.policy", ["--run", "{tmp}/garbage_run", "--out", "{tmp}/p.json"],
     "garbage_run/config.json", False),
]
# What each damaged-input case must leave unwritten (paths under the fixture's folder).
NOT_WRITTEN = {"lasa-cut-config": ["cut_lasa/checkpoints", "cut_lasa/metrics.json"], "table-cut-metrics": ["fig_m"],
               "table-cut-rollouts": ["fig_r"], "render-garbage-config": ["g.png"], "render-cut-qpos": ["c.mp4"],
               "policy-garbage-config": ["p.json"], "bench-reliability-from": ["rel.md"],
               "table-multi-gather-empty": ["g.json"], "lasa-protocol": ["p"], "lasa-fold-range": ["p"],
               "lasa-fold-train": ["p"], "sweep-variant": ["w/summary.json"], "multi-protocol": ["mp"],
               "multi-fold-range": ["mp"], "multi-fold-train": ["mp"],
               "multi-val-demos": ["mv"], "multi-bptt-lrs-ff": ["mv"],
               "score-sensitivity-run": ["ss.json"], "step-probe-opt": ["sp.json"], "floor-shapes": ["floor.json"],
               "recovery-shape": ["rec"], "recovery-folds": ["rec"], "recovery-recipes": ["rec"], "program-sigma": ["prog"],
               "program-segment": ["prog"], "templates-name": ["tpl.json"], "templates-folds": ["tpl.json"], "program-seeds": ["prog"], "program-arms": ["prog"],
               "program-lr-scale": ["prog"], "program-e2e-init": ["prog"], "program-timestep": ["prog"],
               "bench-hugepages-rounds": ["hp.json"], "bench-hugepages-sides": ["hpd", "hpd.json"]}
XFAIL: dict[str, str] = {}  # case id -> reason, for a CLI known to fail its check


# More cases of the same checks, run with ``-m slow`` (the default suite keeps one or two per CLI).
SLOW = {"lasa-steps", "multi-steps", "sim-model", "sim-shape", "sim-batch", "story-shape", "story-nodes",
        "evalsim-noise", "replay-noise-on", "replay-demo", "render-width", "policy-noise", "bench-sim-noise",
        "bench-metrics", "lasa-other-run", "bench-latency-unroll", "table-cut-rollouts", "render-cut-qpos",
        "policy-garbage-config", "multi-bptt-lrs-ff", "templates-folds"}


def _selected(config) -> list:
    slow = "slow" in (config.getoption("-m") or "") and "not slow" not in (config.getoption("-m") or "")
    return [c for c in CASES if slow or c[0] not in SLOW]


@pytest.fixture(scope="module")
def results(tmp_path_factory, pytestconfig):
    tmp = tmp_path_factory.mktemp("bad_input")
    (tmp / "other_sim").mkdir()
    (tmp / "other_sim" / "sim_config.json").write_text(json.dumps(
        {"model": "esl", "shape": "Sshape", "seed": 0, "mode": "end_to_end", "batch": 8, "points": 97}))
    (tmp / "other_lasa").mkdir()
    (tmp / "empty_gather").mkdir()
    from train.configs import get_config

    other = get_config("esl", "Sshape", 0).to_dict()
    other["reservoir"]["n_nodes"] = 77
    (tmp / "other_lasa" / "config.json").write_text(json.dumps(other))
    import numpy as np

    np.savez(tmp / "q.npz", qpos=np.zeros((1, 1, 3, 7)))
    _damaged_runs(tmp, get_config)
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    cases = [[cid, module, [a.format(tmp=tmp) for a in argv]] for cid, module, argv, _, _ in _selected(pytestconfig)]
    (tmp / "_cases.json").write_text(json.dumps(cases))
    server = subprocess.run([sys.executable, str(ROOT / "tests" / "cli_forkserver.py"), str(tmp / "_cases.json"),
                             str(tmp / "_results.json"), "3"], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=1200)
    assert server.returncode == 0, server.stderr[-2000:]
    # The libraries it imports for every command print nothing (each command would print it too).
    assert not [ln for ln in server.stderr.splitlines() if ln.strip() and not _noise(ln)], server.stderr[-2000:]
    done = json.loads((tmp / "_results.json").read_text())
    (tmp / "_cases.json").unlink()
    (tmp / "_results.json").unlink()
    return {**{cid: types.SimpleNamespace(returncode=rc, stdout=out, stderr=err) for cid, (rc, out, err) in done.items()},
            "_tmp": tmp}


def _damaged_runs(tmp: pathlib.Path, get_config) -> None:
    """Run folders with one cut or garbage file each (the other files intact)."""
    import numpy as np

    (tmp / "cut_lasa").mkdir()
    (tmp / "cut_lasa" / "config.json").write_text(json.dumps(get_config("ff", "Sshape", 0).to_dict())[:60])
    metrics = dict(model="esl", shape="Sshape", seed=0, frechet_mean=1.0, latency_ms=1.0, device="cpu",
                   noise_sweep={"0.0": 1.0}, jerk_mean=1.0, dtw_velocity_mean=1.0)
    for name in ("cut_metrics", "cut_rollouts"):
        (tmp / name).mkdir()
        (tmp / name / "metrics.json").write_text(json.dumps(metrics))
        np.savez(tmp / name / "rollouts.npz", pred=np.zeros((7, 9, 2)), demo=np.zeros((7, 9, 2)))
    (tmp / "cut_metrics" / "metrics.json").write_text(json.dumps(metrics)[:30])
    z = tmp / "cut_rollouts" / "rollouts.npz"
    z.write_bytes(z.read_bytes()[:200])
    (tmp / "garbage_run" / "checkpoints").mkdir(parents=True)
    (tmp / "garbage_run" / "config.json").write_text("garbage{{")
    np.savez(tmp / "cut.npz", qpos=np.zeros((1, 1, 30, 7)))
    (tmp / "cut.npz").write_bytes((tmp / "cut.npz").read_bytes()[:300])


def _noise(line: str) -> bool:
    """Lines some libraries print on import, unrelated to the error (absent GPU packages)."""
    return "Failed to import" in line or "warp" in line.lower() or "An NVIDIA GPU may be present" in line


def _marks(cid):
    marks = [pytest.mark.slow] if cid in SLOW else []
    return marks + ([pytest.mark.xfail(strict=True, reason=XFAIL[cid])] if cid in XFAIL else [])


@pytest.mark.parametrize("cid,module,argv,needle,usage", [pytest.param(*c, marks=_marks(c[0])) for c in CASES],
                         ids=[c[0] for c in CASES])
def test_cli_refuses_bad_input(results, cid, module, argv, needle, usage):
    p = results[cid]
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not _noise(ln)]
    assert "Traceback" not in p.stderr, p.stderr[-1500:]
    assert p.returncode == 2, (p.returncode, p.stderr[-800:])
    if usage:  # argparse: usage lines, then the one error line
        lines = [ln for ln in lines if ln.startswith(f"{module.split('.')[-1]}") or "error" in ln]
        lines = lines[-1:]
    assert len(lines) == 1, lines
    assert needle in lines[0], lines[0]
    assert not pathlib.Path(BAD_DIR).exists()
    tmp = results["_tmp"]
    assert not [f for f in NOT_WRITTEN.get(cid, []) if (tmp / f).exists()]
