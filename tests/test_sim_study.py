"""The arm study (studies.arm: its modules and its train / evaluate / merge / report commands): the seed-level bootstrap
against a Python loop over the same draws and on known answers, study.json's schema, the noise matching's
arithmetic and its measurement on a writer whose answer is known, bad input refused with nothing written,
and the whole chain on the point writer."""

import dataclasses
import json
import statistics as pystats

import numpy as np
import pytest

from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim.point_writer import PointWriter
from studies.arm import bootstrap as bs
from studies.arm import noise_match, study_file
from studies.arm.bootstrap import ArmScores
from studies.arm.__main__ import main as arm

LASA_DEMO = 1000


# ------------------------------------------------------------------ the bootstrap
def _loop_stats(base, other, seed_idx, arm_idx):
    """The three statistics of each draw, by explicit loops over the pooled (seed, arm) pairs."""
    out = {k: [] for k in bs.STATS}
    for b in range(len(seed_idx)):
        pairs = [(int(seed_idx[b, k]), int(arm_idx[b, k, j])) for k in range(seed_idx.shape[1])
                 for j in range(arm_idx.shape[2])]
        both = [other.frechet[s, a] - base.frechet[s, a] for s, a in pairs if base.on_board[s, a] and other.on_board[s, a]]
        out["frechet_on_board"].append(sum(both) / len(both) if both else np.nan)
        off = [(not other.on_board[s, a]) - (not base.on_board[s, a]) for s, a in pairs]
        out["off_board_rate"].append(sum(off) / len(off))
        jo = [other.jerk[s, a] for s, a in pairs if np.isfinite(other.jerk[s, a])]
        jb = [base.jerk[s, a] for s, a in pairs if np.isfinite(base.jerk[s, a])]
        out["median_jerk"].append(pystats.median(jo) - pystats.median(jb) if jo and jb else np.nan)
    return {k: np.array(v) for k, v in out.items()}


def _random_scores(rng, seeds, arms, off=0.3, diverged=0.1):
    f = rng.gamma(2.0, 3.0, size=(seeds, arms)) + rng.normal(0, 2, size=(seeds, 1)) ** 2  # a per-seed offset
    gone = rng.random((seeds, arms)) < diverged
    on = (rng.random((seeds, arms)) > off) & ~gone
    j = rng.lognormal(3.0, 0.5, size=(seeds, arms))
    return ArmScores(np.where(gone, np.nan, f), on, np.where(gone, np.nan, j))


def test_bootstrap_matches_a_python_loop_over_the_same_draws():
    rng = np.random.default_rng(3)
    base, other = _random_scores(rng, 4, 6), _random_scores(rng, 4, 6)
    seed_idx, arm_idx = bs.resample_indices(4, 6, 300, seed=11)
    got = bs.statistics(base, other, seed_idx, arm_idx)
    ref = _loop_stats(base, other, seed_idx, arm_idx)
    for k in bs.STATS:
        np.testing.assert_allclose(got[k], ref[k], rtol=1e-12, atol=1e-12, equal_nan=True, err_msg=k)
    r = bs.seed_bootstrap(base, other, resamples=300, seed=11)
    for k in bs.STATS:  # the CI is the percentile interval of those very draws
        ok = ref[k][np.isfinite(ref[k])]
        np.testing.assert_allclose(r[k]["ci"], np.percentile(ok, [2.5, 97.5]), rtol=1e-12)
        assert r[k]["defined"] == len(ok)
    point = _loop_stats(base, other, np.arange(4)[None], np.tile(np.arange(6), (1, 4, 1)))
    for k in bs.STATS:  # the estimate: every arm of every seed once
        np.testing.assert_allclose(r[k]["diff"], point[k][0], rtol=1e-12)


def test_constant_differences_give_a_zero_width_ci_at_that_constant():
    rng = np.random.default_rng(0)
    f = rng.gamma(2.0, 3.0, size=(5, 8))
    on = np.ones((5, 8), bool)
    r = bs.seed_bootstrap(ArmScores(f, on, f), ArmScores(f - 1.25, on, f + 2.0), resamples=500)
    assert r["frechet_on_board"]["diff"] == pytest.approx(-1.25)
    np.testing.assert_allclose(r["frechet_on_board"]["ci"], (-1.25, -1.25), atol=1e-12)
    assert r["off_board_rate"]["ci"] == (0.0, 0.0)
    np.testing.assert_allclose(r["median_jerk"]["ci"], (2.0, 2.0), atol=1e-9)  # a shift moves the median by it


def test_variance_between_seeds_shows_in_the_ci():
    """Every arm of seed s differs by s: arm resampling alone would give a zero-width CI at 2; the seeds'
    resampling spreads it (the mean of 5 draws from {0..4}), and arms' own spread adds to a single seed's."""
    f = np.ones((5, 6))
    on = np.ones((5, 6), bool)
    shift = np.arange(5.0)[:, None] * np.ones((1, 6))
    r = bs.seed_bootstrap(ArmScores(f, on, f), ArmScores(f + shift, on, f), resamples=4000, seed=1)["frechet_on_board"]
    lo, hi = r["ci"]
    assert r["diff"] == pytest.approx(2.0) and hi - lo > 1.5 and lo < 1.2 and hi > 2.8
    one = np.random.default_rng(2).normal(0, 1, size=(1, 40))  # one seed: only the arms vary
    r1 = bs.seed_bootstrap(ArmScores(f[:1, :1].repeat(40, 1), on[:1, :1].repeat(40, 1), f[:1, :1].repeat(40, 1)),
                           ArmScores(1 + one, on[:1, :1].repeat(40, 1), f[:1, :1].repeat(40, 1)), resamples=2000)
    assert r1["frechet_on_board"]["ci"][1] - r1["frechet_on_board"]["ci"][0] > 0.3


def test_off_board_rate_only_pairs_on_board_arms_and_median_jerk():
    f = np.array([[1.0, 2.0, 3.0, np.nan]])
    base = ArmScores(f, np.array([[True, True, True, False]]), np.array([[1.0, 2.0, 9.0, np.nan]]))
    other = ArmScores(f + 10, np.array([[True, False, False, False]]), np.array([[4.0, 5.0, 6.0, 7.0]]))
    r = bs.seed_bootstrap(base, other, resamples=200)
    assert r["frechet_on_board"]["diff"] == 10.0  # arm 0 is the only one on board under both
    assert r["off_board_rate"]["diff"] == pytest.approx(0.5)  # 3/4 - 1/4
    assert r["median_jerk"]["diff"] == pytest.approx(5.5 - 2.0)
    none = ArmScores(f, np.zeros((1, 4), bool), f)
    assert bs.seed_bootstrap(none, none, resamples=100)["frechet_on_board"] == dict(diff=None, defined=0, ci=None)
    with pytest.raises(InvalidConfigError, match="one non-empty shape"):
        bs.seed_bootstrap(base, ArmScores(f[:, :3], other.on_board[:, :3], f[:, :3]))


# ------------------------------------------------------------------ study.json
def _study(arms=3, seeds=(0, 1), labels=("kinematic", "end_to_end"), sigmas=(0.0, 0.01), rng=None):
    rng = rng or np.random.default_rng(0)
    recs = [dict(label=lab, seed=s, sigma=sg, frechet=[float(x) for x in rng.gamma(2, 2, arms)],
                 on_board=[bool(x) for x in rng.random(arms) > 0.2], jerk=[float(x) for x in rng.gamma(2, 2, arms)])
            for lab in labels for s in seeds for sg in sigmas]
    recs[0]["frechet"][0], recs[0]["jerk"][0], recs[0]["on_board"][0] = None, None, False  # a diverged arm
    return study_file.new_study("Sshape", 0, sigmas, arms, 1000, arms, recs, controls=[dict(seed=0, input_noise=0.1)])


def test_study_round_trip_and_merge(tmp_path):
    s = _study()
    study_file.write_study(tmp_path / "s.json", s)
    back = study_file.read_study(tmp_path / "s.json")
    assert back == json.loads(json.dumps(s))
    seeds, scores = study_file.arm_scores(back, "kinematic", 0.0)
    assert seeds == [0, 1] and np.isnan(scores.frechet[0, 0]) and not scores.on_board[0, 0]
    a = dict(s, records=[r for r in s["records"] if r["label"] == "kinematic"], controls=[])
    b = dict(s, records=[r for r in s["records"] if r["label"] == "end_to_end"])
    assert study_file.merge_studies([a, b])["records"] == a["records"] + b["records"]
    with pytest.raises(InvalidConfigError, match="repeats"):
        study_file.merge_studies([s, s])
    with pytest.raises(InvalidConfigError, match="different setups"):
        study_file.merge_studies([a, dict(b, fold=1)])


@pytest.mark.parametrize("damage, match", [
    (lambda s: s["records"][2]["frechet"].pop(), "would not pair"),  # one arm short: misaligned
    (lambda s: s["records"][3].update(jerk=[1.0]), "would not pair"),
    (lambda s: s["records"][1].update(label="esn"), "label must be"),
    (lambda s: s["records"][1].update(sigma=0.5), "sigma one of"),
    (lambda s: s["records"][1]["frechet"].__setitem__(1, None), "diverged arm"),  # null Fréchet, finite jerk
    (lambda s: s["records"][1]["frechet"].__setitem__(1, float("nan")), "diverged arm"),
    (lambda s: s["records"][1].pop("jerk"), "exactly the keys"),
    (lambda s: s.update(sigmas=[0.0, 0.0]), "distinct"),
    (lambda s: s.update(schema="other/1"), "not a study file"),
])
def test_malformed_or_misaligned_studies_are_refused_and_not_written(tmp_path, damage, match):
    s = _study()
    damage(s)
    with pytest.raises(InvalidConfigError, match=match):
        study_file.write_study(tmp_path / "s.json", s)
    assert list(tmp_path.iterdir()) == []


def test_duplicate_records_are_refused():
    s = _study()
    s["records"].append(dict(s["records"][1]))
    with pytest.raises(InvalidConfigError, match="repeats"):
        study_file.validate(s)


def test_report_checks_the_bar(tmp_path):
    from studies.arm.report import BEGIN, END, format_report, write_report

    arms, recs = 8, []
    base = {"kinematic": 10.0, "noise_control": 9.0, "ff": 8.0, "ff_ens": 8.0, "end_to_end": 5.0}
    for lab, f in base.items():
        for s in range(3):
            for sg in (0.0, 0.005, 0.01):
                clean = sg == 0
                fr = [(1.0 if clean else f) + 0.1 * s + 0.01 * a for a in range(arms)]
                on = [True] * arms if clean or lab == "end_to_end" else [a % 2 == 0 for a in range(arms)]
                recs.append(dict(label=lab, seed=s, sigma=sg, frechet=fr, on_board=on, jerk=[2.0] * arms))
    study = study_file.validate(study_file.new_study("Sshape", 0, [0.0, 0.005, 0.01], arms, 1000, arms, recs))
    text = format_report(study, resamples=200)
    assert "**The study's bar: met** (11 of 11 conditions)" in text
    doc = tmp_path / "results_sim.md"
    doc.write_text("# Title\n\n## Old section\nkept\n")
    write_report(doc, text)
    write_report(doc, text)  # twice: the section is replaced, not repeated
    body = doc.read_text()
    assert body.startswith("# Title\n") and body.count(BEGIN) == 1 and body.count(END) == 1 and "kept" in body
    worse = [dict(r, on_board=[True] * arms) if r["label"] == "kinematic" else r for r in recs]
    text = format_report(dict(study, records=worse), resamples=200)
    assert "not met" in text and "NOT met: σ=0.005: end_to_end below kinematic on off-board rate" in text


def test_report_curves_table_from_the_kept_one_call_run(tmp_path):
    """The curves table of the kept H100 run, against a plain-Python reading of its curve files."""
    import shutil

    from studies.arm.report import curve_summary, format_report, read_curves

    src = "docs/sim/program_h100_one_call"
    for f in ("study.json", "e2e_curves.json"):  # FF's curves left out: only what lies beside is read
        shutil.copy(f"{src}/{f}", tmp_path / f)
    curves = read_curves(tmp_path / "study.json")
    assert list(curves) == ["end_to_end"]
    c = json.load(open(f"{src}/e2e_curves.json"))
    rows = curve_summary(c)
    for i, r in enumerate(rows):
        v0 = [v for v in c["val"] if v["step"] == 0][0]["loss"][i]
        col = [step[i] for step in c["loss"]]
        assert r["val0"] == v0 and r["kept_step"] == c["best"][i]["step"]
        assert r["change"] == pytest.approx(c["best"][i]["loss"] / v0 - 1, rel=1e-12)
        assert r["first"] == pytest.approx(sum(col[:20]) / 20, rel=1e-12)
        assert r["last"] == pytest.approx(sum(col[-20:]) / 20, rel=1e-12)
    assert all(r["change"] < 0 and r["last"] < r["first"] for r in rows)  # the record's finding: every seed trained
    text = format_report(study_file.read_study(tmp_path / "study.json"), resamples=200, curves=curves)
    assert f"| end_to_end | 4 | 200 | {rows[4]['val0']:.4f} | {rows[4]['kept_step']} |" in text
    assert "ff_end_to_end | 0 |" not in text


# ------------------------------------------------------------------ noise matching
def test_noise_matching_arithmetic_on_a_known_case():
    # RMS feedback error 5 at sigma, 3 at 0: the noise causes sqrt(25 - 9) = 4 LASA units, sqrt(8) per
    # coordinate, / scale 2 -> sqrt(2) model units; the recipe's own 0.02 adds in variance.
    r = noise_match.matched_noise(25.0, 9.0, scale=2.0, base=0.02)
    assert (r["rms_noisy"], r["rms_clean"], r["rms_induced"]) == (5.0, 3.0, 4.0)
    assert r["induced_std"] == pytest.approx(np.sqrt(2.0))
    assert r["input_noise"] == pytest.approx(np.sqrt(0.02**2 + 2.0))
    assert noise_match.matched_noise(4.0, 9.0, 1.0, 0.0)["input_noise"] == 0.0  # no more error than without noise
    pen, wp = np.zeros((2, 7, 2)), np.zeros((2, 6, 2))
    pen[1, 3], wp[1, 5] = (1.0, 1.0), (0.0, 3.0)  # arm 1: query 1 sees (1, 1), query 2 misses by (0, -3)
    np.testing.assert_array_equal(noise_match.feedback_errors(pen, wp, 3), [[0.0, 0.0], [2.0, 9.0]])
    from esl_mjx.learn.config import OptimiserConfig, RunConfig

    c = noise_match.control_config(RunConfig(optimiser=OptimiserConfig(steps=200, warmup_steps=10, decay_steps=190)),
                                   0.3, 17)
    assert (c.optimiser.steps, c.optimiser.decay_steps, c.data.input_noise, c.optimiser.warmup_steps) == (
        217, 207, 0.3, 10)
    with pytest.raises(InvalidConfigError):
        noise_match.control_config(c, 0.3, -1)


class _ExactWriter(PointWriter):
    """The pen lands on each waypoint plus N(0, sigma² I): the feedback error's per-coordinate std is sigma."""

    def params(self, qpos_noise=0.0, ctrl_noise=0.0, gain=1.0):
        return super().params(qpos_noise, ctrl_noise, gain)


def test_measured_feedback_noise_recovers_a_known_writer_noise():
    from esl_mjx.data import lasa
    from esl_mjx.data.windows import fit_normaliser
    from esl_mjx.learn.config import DataConfig, ReservoirConfig, RunConfig
    from esl_mjx.learn.policies import init_policy
    from esl_mjx.sim.programs import SimPrograms

    demos = lasa.load("S").pos[1:]
    cfg = RunConfig(model="esl", hidden=16, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                    data=DataConfig(input_noise=0.0))
    policy, params, _ = init_policy(cfg, fit_normaliser(demos))
    sigma = 2.0  # LASA units (the point writer's noise is on the pen)
    r = noise_match.measure_feedback_noise(policy, params, cfg, SimPrograms(_ExactWriter()), demos, sigma, arms=24,
                                           points=481, seed=0)
    scale = float(params["norm"].scale)
    assert r["rms_clean"] == 0.0 and r["finite_arms"] == 24 and r["queries"] == 10
    assert r["input_noise"] == pytest.approx(sigma / scale, rel=0.1)
    with pytest.raises(InvalidConfigError, match="points"):
        noise_match.measure_feedback_noise(policy, params, cfg, None, demos, sigma, arms=2, points=LASA_DEMO + 1, seed=0)


# ------------------------------------------------------------------ bad input: exit 2, nothing written
def _fake_run(path, **over):
    """A directory with only a held-out RunConfig: enough for every check made before compute."""
    from studies.arm.config import study_config

    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps(dataclasses.replace(study_config("kinematic", "Sshape", 0, 0),
                                                                     **over).to_dict()))
    return path


@pytest.mark.parametrize("flags, what", [
    (["--sigma", "0,-0.01"], "--sigma value -0.01"),
    (["--sigma", "0,abc"], "--sigma must be comma-separated"),
    (["--sigma", ","], "--sigma is empty"),
    (["--sigma", "0,0.01,0.01"], "listed twice"),
    (["--points", str(LASA_DEMO + 1)], "--points 1001"),
])
def test_evaluate_refuses_bad_input_with_nothing_written(tmp_path, capsys, flags, what):
    run = _fake_run(tmp_path / "runs" / "kin")
    out = tmp_path / "out" / "study.json"
    assert arm(["evaluate", "--runs", str(run), "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and what in err[0]
    assert not (tmp_path / "out").exists()


def test_evaluate_refuses_runs_of_other_folds_and_bad_studies(tmp_path, capsys):
    a, b = _fake_run(tmp_path / "a"), _fake_run(tmp_path / "b", fold=1, seed=1)
    out = tmp_path / "out" / "study.json"
    assert arm(["evaluate", "--runs", str(a), str(b), "--out", str(out)]) == 2
    assert "holds out" in capsys.readouterr().err
    c = _fake_run(tmp_path / "c", protocol="train", fold=None)
    assert arm(["evaluate", "--runs", str(c), "--out", str(out)]) == 2
    assert "not trained with one demo held out" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    s = _study()
    s["records"][0]["on_board"].pop()
    bad.write_text(json.dumps(s))
    assert arm(["report", str(bad), "--out", str(tmp_path / "out" / "r.md")]) == 2
    assert "would not pair" in capsys.readouterr().err
    assert arm(["merge", str(bad), "--out", str(out)]) == 2
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("flags, what", [
    (["--noise", "0,0.01"], "one joint noise"),
    (["--noise", "x"], "comma-separated"),
    (["--noise", "0.01", "--points", str(LASA_DEMO + 1)], "--points 1001"),
    (["--noise", "0.01", "--arms", "0"], "--arms 0"),
])
def test_train_refuses_bad_input_with_nothing_written(tmp_path, capsys, flags, what):
    kin = _fake_run(tmp_path / "kin")
    wd = tmp_path / "nc"
    assert arm(["train", "--label", "noise_control", "--kinematic", str(kin), "--workdir", str(wd), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and what in err[0] and not wd.exists()


# ------------------------------------------------------------------ the whole chain on the point writer
def test_held_out_sim_runs_train_on_the_other_demos():
    from esl_mjx.data import lasa
    from esl_mjx.sim.config import SimConfig
    from esl_mjx.sim.pipeline import demo_split
    from studies.arm.config import study_config

    data = lasa.load("S")
    tr, sc = demo_split(SimConfig(run=study_config("kinematic", "Sshape", 0, 2)), data)
    assert tr.shape[0] == 6 and sc.shape[0] == 1 and np.array_equal(sc[0], data.pos[2])
    assert not any(np.array_equal(d, data.pos[2]) for d in tr)
    with pytest.raises(InvalidConfigError, match="needs a fold"):
        SimConfig(run=dataclasses.replace(study_config("kinematic", "Sshape", 0, 2), fold=None))


@pytest.mark.slow
def test_the_chain_on_the_point_writer(tmp_path, monkeypatch):
    """kinematic, ff (LASA, demo 0 held out) -> end to end (point writer) -> noise_control (measured, then
    trained with the matched steps) -> evaluate -> study.json -> report, through ``python -m studies arm``'s main."""
    from esl_mjx.learn.pipeline import train_and_evaluate as train_lasa
    from esl_mjx.sim import pipeline as sim
    from esl_mjx.sim.programs import SimPrograms
    from studies.__main__ import main as studies
    from studies.arm.config import study_config
    from train.configs.sim import default_config

    writer = PointWriter()
    monkeypatch.setattr("esl_mjx.sim.writer.build_writer", lambda xml=None, **kw: writer)
    kin, ff, e2e, nc = (tmp_path / n for n in ("kin", "ff", "e2e", "nc"))
    kin_cfg = study_config("kinematic", "Sshape", 0, 0, steps=2)
    kin_cfg = dataclasses.replace(kin_cfg, hidden=16, reservoir=dataclasses.replace(kin_cfg.reservoir, n_nodes=64,
                                                                                    connectivity=0.1))
    train_lasa(kin_cfg, kin, progress=False)
    train_lasa(dataclasses.replace(study_config("ff", "Sshape", 0, 0, steps=2), hidden=16), ff, progress=False)
    cfg = default_config(steps=2, init_run=str(kin), points=49, batch=4, noise=0.5, eval_noise=(), select_batch=2,
                         select_every=1)
    m = sim.train_and_evaluate(cfg, e2e, programs=SimPrograms(writer), progress=False)
    assert m["steps"] == 2
    common = ["--kinematic", str(kin), "--workdir", str(nc), "--arms", "4", "--points", "97"]
    assert studies(["arm", "train", "--label", "noise_control", "--noise", "0.5", *common]) == 0
    assert not (nc / "config.json").exists()  # measured only
    assert studies(["arm", "train", "--label", "noise_control", "--end-to-end", str(e2e), "--noise", "0.2", *common]) == 2
    assert studies(["arm", "train", "--label", "noise_control", "--end-to-end", str(e2e), "--no-progress", *common]) == 0
    match = json.loads((nc / "noise_match.json").read_text())
    nm = json.loads((nc / "metrics.json").read_text())["noise_match"]
    # the kinematic ESL is the ridge recipe (esl_cv): its control is the same ridge fit at the matched noise, no step
    assert nm == match and match["steps"] == match["kinematic_steps"] == 0 and match["sim_steps"] == 2
    assert match["input_noise"] > 0.02
    from esl_mjx.learn.run_dir import read_policy_config

    ctl = read_policy_config(nc)
    assert ctl.data.input_noise == match["input_noise"] and ctl.readout == kin_cfg.readout
    out = tmp_path / "study.json"
    assert studies(["arm", "evaluate", "--runs", str(kin), str(ff), str(e2e), str(nc), "--out", str(out), "--sigma",
                    "0,0.5", "--repeats", "2", "--points", "49"]) == 0
    study = study_file.read_study(out)
    assert {(r["label"], r["sigma"]) for r in study["records"]} == {
        (lab, s) for lab in ("kinematic", "ff", "end_to_end", "noise_control") for s in (0.0, 0.5)}
    assert study["arms"] == 2 and study["controls"][0]["input_noise"] == match["input_noise"]
    assert [(r["label"], r.get("from")) for r in study["runs"]] == [
        ("kinematic", None), ("ff", None), ("end_to_end", str(kin)), ("noise_control", None)]
    md = tmp_path / "r.md"
    assert studies(["arm", "report", str(out), "--out", str(md), "--resamples", "200"]) == 0
    assert "The study's bar" in md.read_text()


def test_a_rerun_keeps_the_evaluations_of_an_earlier_call(tmp_path):
    """studies.arm program: (label, seed) pairs already in OUT/study.json at the same sigmas, repeats and
    points are not evaluated again; another sigma list, repeats or length evaluates everything."""
    import types

    from studies.arm.study_run import _evaluated

    runs = [{"label": "kinematic", "seed": 0, "run": "r/k0"}, {"label": "ff", "seed": 2, "run": "r/f2"}]
    (tmp_path / "study.json").write_text(json.dumps(dict(sigmas=[0.0, 0.01], repeats=8, points=1000, runs=runs)))
    a = types.SimpleNamespace(repeats=8, points=1000)
    assert _evaluated(tmp_path, [0.0, 0.01], a) == {("kinematic", 0), ("ff", 2)}
    assert _evaluated(tmp_path, [0.0, 0.005], a) == set()
    assert _evaluated(tmp_path, [0.0, 0.01], types.SimpleNamespace(repeats=4, points=1000)) == set()
    assert _evaluated(tmp_path / "none", [0.0], a) == set()
