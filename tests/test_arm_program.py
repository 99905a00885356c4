"""The whole arm study in one process (``python -m studies.arm program``) at toy sizes on the CPU: the same
script the GPU call runs, every step to the report; its end-to-end runs read back as the study's labels
(bad input: tests/test_bad_input.py)."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
# The GPU script's program section at toy sizes: its environment variables, then the flags it passes on.
TOY = dict(SEEDS="0,2", E2E_STEPS="3", E2E_ARMS="2", E2E_POINTS="49", SELECT_ARMS="2", SELECT_EVERY="2",
           MATCH_ARMS="2", MATCH_POINTS="49", REPEATS="2", POINTS="49", SIGMAS="0,0.01", UNTIL="100000", CAP="1500",
           EXTRA="--nodes 100 --lasa-steps 2 --resamples 200 --ff-e2e --no-compile-ahead")


def _gpu_script(out: pathlib.Path, timeout=1600, extra=None):
    """``bash studies/arm/gpu.sh program`` on this machine's venv (no wheels installed), XLA's CPU backend at
    -O0: the same programs, minutes less compile (a dry run, not a measurement); ``extra``: more variables."""
    env = dict(os.environ, **dict(TOY, **(extra or {})), OUT=str(out), W=str(out / "runs"), CACHE_DIR=str(out / "jaxcache"),
               INSTALL_WHEELS="0", PY=sys.executable,
               XLA_FLAGS=os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0")
    return subprocess.run(["bash", "studies/arm/gpu.sh", "program"], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT, env=env)


# About ten minutes of CPU (the MJX closed loops of three architectures and the stacked end-to-end step
# compile): slow, so the default suite stays within its time; run with ``-m slow``.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("program")
    r = _gpu_script(out)
    assert r.returncode == 0, r.stdout[-4000:] + (out / "log.txt").read_text()[-4000:]
    assert (out / "device.txt").read_text().startswith("no GPU")
    return out


def test_every_step_runs_and_the_study_holds_every_label_and_seed(study):
    from studies.arm.study_file import read_study

    s = read_study(study / "study.json")
    got = {(r["label"], r["seed"]) for r in s["records"]}
    assert got == {(label, seed) for label in ("kinematic", "ff", "ff_ens", "end_to_end", "noise_control",
                                               "ff_end_to_end") for seed in (0, 2)}
    assert s["sigmas"] == [0.0, 0.01] and s["points"] == 49 and len(s["controls"]) == 2
    report = (study / "results_sim.md").read_text()
    assert "end_to_end" in report
    lines = report.splitlines()
    # per σ: FF end to end's own row, and end_to_end − ff_end_to_end among the paired differences
    assert sum("| ff_end_to_end |" in ln and not ln.startswith("| ff_end_to_end |") for ln in lines) == 2 * len(s["sigmas"])
    # the curves table: one row per fine-tune and seed, in the program's seed order, from the curve files
    curves = [ln for ln in lines if ln.startswith(("| end_to_end |", "| ff_end_to_end |"))]
    assert [ln.split("|")[1:3] for ln in curves] == [[f" {lab} ", f" {seed} "] for lab in ("end_to_end", "ff_end_to_end")
                                                      for seed in (0, 2)]
    assert all(ln.split("|")[3].strip() == "3" for ln in curves)  # the steps each fine-tune took
    steps = [json.loads(line)["what"] for line in (study / "timing.jsonl").read_text().splitlines()]
    assert steps[0] == "start" and steps[-1] == "report written"


def test_the_one_program_trains_each_seed_and_keeps_its_curves(study):
    from esl_mjx.learn.run_dir import load_policy
    from studies.arm.records import study_label

    curves = json.loads((study / "e2e_curves.json").read_text())
    assert len(curves["loss"]) == 3 and all(len(row) == 2 for row in curves["loss"])
    assert np.all(np.isfinite(curves["loss"])) and curves["loss"][0][0] != curves["loss"][0][1]  # two seeds
    assert [v["step"] for v in curves["val"]] == [0, 2]
    for seed in (0, 2):
        run = study / "runs" / f"e2e_{seed}"
        assert study_label(run) == "end_to_end"
        m = json.loads((run / "metrics.json").read_text())
        assert m["steps"] == 3 and m["seed"] == seed and len(m["loss_history"]) == 3
        _, params, cfg = load_policy(run)
        _, kin, _ = load_policy(study / "runs" / f"kinematic_{seed}")
        moved = [float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) for a, b in
                 zip(jax_leaves(params["trainable"]["embed"]), jax_leaves(kin["trainable"]["embed"]))]
        kept = m["selected"]["step"]
        assert (max(moved) > 0) == (kept > 0), (moved, kept)  # step 0 kept: the kinematic policy itself
        frozen = [np.array_equal(np.asarray(a), np.asarray(b)) for a, b in
                  zip(jax_leaves(params["trainable"]["readout"]), jax_leaves(kin["trainable"]["readout"]))]
        assert all(frozen)  # --e2e-train embed
        ff = json.loads((study / "runs" / f"ff_e2e_{seed}" / "metrics.json").read_text())
        assert ff["steps"] == m["steps"] and ff["model"] == "ff"  # FF fine-tuned for as many steps as the ESL


def jax_leaves(tree):
    import jax

    return jax.tree.leaves(tree)


def test_later_labels_are_drawn_by_the_programs_the_first_compiled(study):
    """The seeds of one architecture are evaluated by one stacked program: once the kinematic ESL's has
    compiled, the end-to-end and control ESLs' evaluations (same architecture, same seeds) build nothing;
    the kinematic and end-to-end ESLs are on the arm before FF is trained (a call cut short keeps them)."""
    lines = [json.loads(line) for line in (study / "timing.jsonl").read_text().splitlines()]
    notes = {r["what"]: r for r in lines}
    built = {k: v["compiles"] + v["cache_hits"] for k, v in notes.items()}
    assert built["end_to_end evaluated on the arm"] == built["kinematic evaluated on the arm"]
    assert built["noise_control evaluated on the arm"] == built["noise_control seed 2 trained"]
    assert built["kinematic evaluated on the arm"] > built["end to end trained"]
    order = [r["what"] for r in lines]
    assert order.index("end_to_end evaluated on the arm") < order.index("ff seed 0 trained")


@pytest.fixture(scope="module")
def from_control(tmp_path_factory):
    """The same toy study with the fine-tune started from the noise control (``E2E_INIT=noise_control``), the
    default ``esl`` as the kinematic ESL (``KINEMATIC=esl``), the fine-tunes through the fast writer and
    their steps compiled ahead (the study above compiles them where they start: its compile counts are
    its own thread's), and a deadline that cuts the ESL's fine-tune to its first step (so FF's, as many
    steps, is compiled ahead for the steps it will take, not the planned ones)."""
    out = tmp_path_factory.mktemp("program_from_control")
    r = _gpu_script(out, extra=dict(E2E_INIT="noise_control", KINEMATIC="esl", E2E_IK="1", E2E_DT="0.005", UNTIL="1",
                                    EXTRA="--nodes 100 --lasa-steps 2 --resamples 200 --ff-e2e"))
    assert r.returncode == 0, r.stdout[-4000:] + (out / "log.txt").read_text()[-4000:]
    return out


def test_a_fine_tune_from_the_control_loads_the_control_trained_before_it(from_control):
    """With ``--e2e-init noise_control`` the control is trained before the fine-tune, matched to the planned
    steps, and the fine-tune's frozen readout is the control's (a ridge refit on noisy windows: not the
    kinematic ESL's); the kinematic ESL and its control are the default ``esl``'s recipe; the fine-tune
    trains through the fast writer it was given (``E2E_IK=1 E2E_DT=0.005``), the rest keep the reference;
    every label is still drawn."""
    from esl_mjx.learn.run_dir import load_policy
    from studies.arm.study_file import read_study

    order = [json.loads(line)["what"] for line in (from_control / "timing.jsonl").read_text().splitlines()]
    first_step = next(i for i, w in enumerate(order) if w.startswith("end to end step 0:"))
    assert order.index("noise_control seed 2 trained") < order.index("end to end starts from noise_control") < first_step
    for seed in (0, 2):
        runs = from_control / "runs"
        e2e_config = json.loads((runs / f"e2e_{seed}" / "config.json").read_text())
        assert (e2e_config["ik_iterations"], e2e_config["timestep"]) == (1, 0.005)
        match = json.loads((runs / f"noise_control_{seed}" / "noise_match.json").read_text())
        assert match["sim_steps"] == 3 and match["end_to_end"] == str(runs / f"e2e_{seed}")
        _, e2e, _ = load_policy(runs / f"e2e_{seed}")
        _, nc, _ = load_policy(runs / f"noise_control_{seed}")
        _, kin, _ = load_policy(runs / f"kinematic_{seed}")
        for label in ("kinematic", "noise_control"):
            readout = json.loads((runs / f"{label}_{seed}" / "config.json").read_text())["readout"]
            assert readout["ridge_rule"] == "recovery" and readout["warm_noises"] == [0.1, 0.2], (label, readout)
        moved = []
        for a, b, c in zip(jax_leaves(e2e["trainable"]["readout"]), jax_leaves(nc["trainable"]["readout"]),
                           jax_leaves(kin["trainable"]["readout"])):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
            moved.append(float(np.max(np.abs(np.asarray(b) - np.asarray(c)))))
        assert max(moved) > 1e-3, moved  # the control's refit readout, not the kinematic ESL's
    got = {r["label"] for r in read_study(from_control / "study.json")["records"]}
    assert got == {"kinematic", "ff", "ff_ens", "end_to_end", "noise_control", "ff_end_to_end"}
    # both fine-tunes ran the steps compiled ahead (from the first seed's kinematic and FF runs)
    assert order.index("e2e (esl): step compiled ahead") < first_step
    assert "ff_e2e (ff): step compiled ahead" in order
    assert not [w for w in order if "compiling it" in w or "failed" in w], order
    assert [json.loads((from_control / "runs" / f"{n}_0" / "metrics.json").read_text())["steps"]
            for n in ("e2e", "ff_e2e")] == [1, 1]  # the deadline's one step, and FF's as many
