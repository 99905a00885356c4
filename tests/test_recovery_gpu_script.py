"""The recovery study's GPU script (studies/recovery/gpu.sh) on this CPU at toy sizes: the study on one fold
of S (two recipes, a 60-node reservoir) beside the pipeline's FF (2 steps) on the same fold, both records
written into $OUT."""

import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_dry_run_writes_the_study_and_pipeline_records(tmp_path):
    (tmp_path / "partial").mkdir()
    env = dict(os.environ, OUT=str(tmp_path / "out"), W=str(tmp_path), PY=sys.executable, INSTALL_WHEELS="0",
               PARTIAL=str(tmp_path / "partial"), SHAPES="S", FOLDS="0", NODES="60", RECIPES="esl_cv,dart",
               PIPELINE="ff", STEPS="2", JOBS="1", LIMIT="900")
    r = subprocess.run(["bash", "studies/recovery/gpu.sh"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=1200)
    log = (tmp_path / "out" / "all.log").read_text()
    assert r.returncode == 0, r.stderr[-2000:] + log[-2000:]
    study = json.loads((tmp_path / "out" / "S.json").read_text())
    assert study["n_nodes"] == 60 and set(study["folds"]) == {"0"}
    fold = study["folds"]["0"]
    assert set(fold["recipes"]) == {"esl_cv", "dart"} and set(fold["inner"]) == {"plain21", "dart_s0.05", "dart_s0.1",
                                                                                 "dart_s0.2"}
    assert all(np.isfinite(v["heldout"]["frechet"]) and len(v["heldout"]["q5"]["rho_tail"]) == 8
               for v in fold["recipes"].values())
    assert np.allclose(fold["templates"]["shifted_mean"]["q5"]["rho_tail"], 1.0, atol=1e-5)  # open loop: ρ = 1
    runs = json.loads((tmp_path / "out" / "pipeline.json").read_text())["runs"]
    (run,) = runs.values()
    assert run["variant"] == "ff" and run["shape"] == "Sshape" and run["fold"] == 0
    assert np.isfinite(run["heldout"]["frechet"])
