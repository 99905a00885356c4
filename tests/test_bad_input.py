"""Every CLI refuses bad input before compute: exit 2, one line on stderr naming the value, no traceback.

All commands start at once in a module fixture (a few in parallel) so the suite pays the
import time of ~30 Python processes only a few times over.
"""

import concurrent.futures
import json
import os
import pathlib
import subprocess
import sys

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
    ("multi-shapes", "train.lasa_multi", ["--model", "esl", "--shapes", "Zzz", "--workdir", "{tmp}/m"], "Zzz", False),
    ("multi-workdir", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", BAD_DIR], BAD_DIR, False),
    ("multi-steps", "train.lasa_multi", ["--model", "ff", "--shapes", "S", "--workdir", "{tmp}/m", "--steps", "-1"],
     "-1", False),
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
    ("policy-run", "eval.policy", ["--run", "/nonexistent/run"], "/nonexistent/run", False),
    ("policy-noise", "eval.policy", ["--run", "{tmp}/x", "--noise", "nan"], "nan", False),
    ("bench-latency", "bench.latency", ["--nodes", "-5"], "-5", False),
    ("bench-latency-multi", "bench.latency_multi", ["--shapes", "Zzz"], "Zzz", False),
    ("bench-sim", "bench.sim", ["--batches", "0,x"], "0,x", False),
    ("bench-sim-noise", "bench.sim", ["--noise", "nan", "--quick"], "nan", False),
    ("bench-sim-grad", "bench.sim_grad", ["--batch", "0"], "batch", False),
    ("bench-train-step", "bench.train_step", ["--steps", "0"], "0", False),
    ("bench-matvec", "bench.matvec", ["--batch", "0"], "0", False),
    ("bench-latency-unroll", "bench.latency", ["--unroll", "0"], "0", True),
    ("bench-metrics", "bench.metrics", ["--repeats", "-1"], "-1", False),
    ("bench-run", "bench.run", ["--only", "bogus"], "bogus", False),
    ("bench-reliability", "bench.reliability", ["--kills", "0"], "0", True),
]
XFAIL: dict[str, str] = {}  # case id -> reason, for a CLI known to fail its check


# More cases of the same checks, run with ``-m slow`` (the default suite keeps one or two per CLI).
SLOW = {"lasa-steps", "multi-steps", "sim-model", "sim-shape", "sim-batch", "story-shape", "story-nodes",
        "evalsim-noise", "replay-noise-on", "replay-demo", "render-width", "policy-noise", "bench-sim-noise",
        "bench-metrics", "lasa-other-run", "bench-latency-unroll"}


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
    from train.configs import get_config

    other = get_config("esl", "Sshape", 0).to_dict() | {"n_nodes": 77}
    (tmp / "other_lasa" / "config.json").write_text(json.dumps(other))
    import numpy as np

    np.savez(tmp / "q.npz", qpos=np.zeros((1, 1, 3, 7)))
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}

    def run(case):
        cid, module, argv, _, _ = case
        argv = [a.format(tmp=tmp) for a in argv]
        p = subprocess.run([sys.executable, "-m", module, *argv], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=300)
        return cid, p

    with concurrent.futures.ThreadPoolExecutor(3) as pool:
        return dict(pool.map(run, _selected(pytestconfig)))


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
