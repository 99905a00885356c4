"""The held-out protocol: what a fold trains on, what it scores, and the two dynamics probes.

References: the scored drawing is rescored by ``similaritymeasures`` (the field's oracle);
"never trained on" is checked by replacing the held-out demo with garbage and getting the same
trained parameters bit for bit; the convergence probe against a hand computation on a policy
whose drawing is known in closed form.
"""

import json

import numpy as np
import pytest
import similaritymeasures

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn import pipeline
from esl_mjx.learn.config import EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig, RunConfig
from esl_mjx.learn.evaluation import convergence, start_perturbation
from esl_mjx.learn.protocol import split, start_offsets
from esl_mjx.run.run_dir import read_npz
from closed_form_policies import glide, tamper_demo

TINY = dict(model="ff", shape="S", hidden=8, optimiser=OptimiserConfig(steps=3, warmup_steps=1, decay_steps=2),
            evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1, start_radii=(2.0,),
                                        start_angles=2))


@pytest.mark.parametrize("kw,match", [
    (dict(protocol="loo"), "protocol='loo'"),
    (dict(protocol="heldout", fold=7), "fold=7"),
    (dict(protocol="heldout", fold=-1), "fold=-1"),
    (dict(protocol="train", fold=2), "fold=2: a fold needs protocol 'heldout'"),
])
def test_bad_protocol_is_refused_at_construction(kw, match):
    with pytest.raises(InvalidConfigError, match=match):
        RunConfig(**kw)


def test_split_leaves_exactly_one_demo_out():
    for k in range(7):
        tr, sc = split("heldout", k)
        assert sc == (k,) and set(tr) | {k} == set(range(7)) and k not in tr


def test_start_offsets_lie_on_their_circles():
    o = start_offsets((2.0, 5.0), 8)
    np.testing.assert_allclose(np.linalg.norm(o, axis=1), [2.0] * 8 + [5.0] * 8, rtol=1e-6)
    np.testing.assert_allclose(o[:8].sum(0), 0.0, atol=1e-5)  # evenly spaced


def test_a_fold_scores_its_heldout_demo_and_never_sees_it(tmp_path, monkeypatch):
    cfg = RunConfig(**TINY, protocol="heldout", fold=3)
    m = pipeline.train_and_evaluate(cfg, tmp_path / "a", progress=False)
    r = read_npz(tmp_path / "a" / "rollouts.npz")
    demo3 = lasa.load("S").pos[3]
    np.testing.assert_array_equal(r["demo"], demo3[None])
    oracle = similaritymeasures.frechet_dist(r["pred"][0].astype(np.float64), demo3.astype(np.float64))
    assert m["frechet_mean"] == pytest.approx(oracle, rel=1e-4)
    assert m["protocol"] == "heldout" and m["fold"] == 3 and m["scored_demos"] == [3]
    assert m["heldout_frechet_per_fold"] == [m["frechet_mean"]] and m["training_demos_frechet_mean"] > 0
    assert set(m["start_perturbation"]) == {"2.0"} and m["convergence"]["points"] >= 2000

    # The same fold with demo 3 replaced by garbage after its start point trains to the same model:
    # the same scores on the training demos and the same drawing from demo 3's start, bit for bit.
    tamper_demo(monkeypatch, 3)
    m2 = pipeline.train_and_evaluate(cfg, tmp_path / "b", progress=False)
    assert m2["training_demos_frechet_mean"] == m["training_demos_frechet_mean"]
    pa, pb = (read_npz(tmp_path / d / "rollouts.npz")["pred"] for d in ("a", "b"))
    np.testing.assert_array_equal(pa, pb)
    assert m2["frechet_mean"] != m["frechet_mean"]  # scored against the garbage: the check can fail


def test_every_fold_is_the_mean_of_its_folds(tmp_path):
    cfg = RunConfig(**TINY, protocol="heldout")
    m = pipeline.train_and_evaluate(cfg, tmp_path, progress=False)
    per_fold = [json.loads((tmp_path / "folds" / str(k) / "metrics.json").read_text()) for k in range(7)]
    assert [p["fold"] for p in per_fold] == list(range(7))
    assert m["heldout_frechet_per_fold"] == [p["frechet_mean"] for p in per_fold]
    assert m["frechet_mean"] == pytest.approx(np.mean(m["heldout_frechet_per_fold"]), rel=1e-12)
    assert m["start_perturbation"]["2.0"] == pytest.approx(np.mean([p["start_perturbation"]["2.0"] for p in per_fold]))
    r = read_npz(tmp_path / "rollouts.npz", keys=("pred", "demo"))
    np.testing.assert_array_equal(r["demo"], lasa.load("S").pos)  # demo k scored by fold k, in order
    assert r["pred"].shape[:1] == (7,) and m["fold"] is None


def test_convergence_of_a_drawing_known_in_closed_form():
    demo = np.stack([np.linspace(10.0, 0.0, 50), np.zeros(50)], -1)[None].astype(np.float32)  # ends at 0
    c = convergence(glide([0.0, 0.0], 0.5), None, demo, tol=1.0)
    # from x=10 at 0.5 per point: first within 1 of the goal at x=0.5, then 0.5 more to the goal
    assert c["final_distance_mean"] == pytest.approx(0.0, abs=1e-6)
    assert c["path_after_reaching_mean"] == pytest.approx(0.5, abs=1e-5)
    assert c["reached_fraction"] == 1.0
    # a drawing that stops 3 units short never reaches the end point
    c2 = convergence(glide([3.0, 0.0], 0.5), None, demo, tol=1.0)
    assert c2["final_distance_mean"] == pytest.approx(3.0, abs=1e-5) and c2["reached_fraction"] == 0.0
    assert c2["path_after_reaching_mean"] is None


def test_start_perturbation_of_a_policy_that_ignores_its_start():
    # a glide to the demo's end from a start displaced by r: Fréchet = the start's distance to the demo's start
    demo = np.stack([np.linspace(10.0, 0.0, 41), np.zeros(41)], -1)[None].astype(np.float32)
    sp = start_perturbation(glide([0.0, 0.0], 0.25), None, demo, radii=(2.0,), n_angles=4)
    assert sp["2.0"] == pytest.approx(2.0, abs=1e-4)


def test_inner_fold_ridge_selection_never_sees_the_scored_demo(tmp_path, monkeypatch):
    from esl_mjx.learn import ridge_selection

    seen = []
    real_eval = ridge_selection.evaluate

    def spy(policy, params, demos, *a, **kw):
        seen.append(np.asarray(demos)[:, 0].copy())  # the start points of what was scored
        return real_eval(policy, params, demos, *a, **kw)

    monkeypatch.setattr(ridge_selection, "evaluate", spy)
    cfg = RunConfig(model="esn", shape="S", protocol="heldout", fold=2,
                    reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1),
                    readout=ReadoutConfig(warm_ridges=(1e-6, 1.0), ridge_selection="inner_folds"),
                    evaluation=EvaluationConfig(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1,
                                                start_radii=(2.0,), start_angles=1))
    m = pipeline.train_and_evaluate(cfg, tmp_path, progress=False)
    record = json.loads((tmp_path / "ridge.json").read_text())
    held_start = lasa.load("S").pos[2, 0]
    assert len(seen) == 2 * 6 and not any(np.allclose(s, held_start) for s in np.concatenate(seen))
    scores = {lam: r["score"] for lam, r in record["by_ridge"].items()}
    assert record["ridge"] == float(min(scores, key=scores.get)) == m["ridge"]
    for r in record["by_ridge"].values():  # the score is the mean of the 6 inner folds
        assert len(r["inner_fold_frechet"]) == 6 and r["score"] == pytest.approx(np.mean(r["inner_fold_frechet"]))


def test_protocol_table_statistics_against_a_hand_computation():
    from scipy import stats

    from esl_mjx.report.protocols import format_protocol_table, protocol_table

    rng = np.random.default_rng(3)
    vals = rng.uniform(1, 5, size=(3, 7))  # seed x fold
    runs = {f"esl_cv/Sshape/fold{k}_seed{s}": {"frechet_mean": float(vals[s, k]),
                                               "convergence": {"final_distance_mean": float(10 * vals[s, k])}}
            for s in range(3) for k in range(7)}
    runs.update({f"esl_cv/Sshape/train_seed{s}": {"frechet_mean": float(s + 1.0)} for s in range(3)})
    row = protocol_table(runs)[("esl_cv", "Sshape")]
    per_seed = vals.mean(axis=1)
    half = stats.t.ppf(0.975, 2) * per_seed.std(ddof=1) / np.sqrt(3)
    assert row["heldout"]["mean"] == pytest.approx(per_seed.mean())
    assert row["heldout"]["ci95"] == pytest.approx((per_seed.mean() - half, per_seed.mean() + half))
    s, k = np.unravel_index(vals.argmax(), vals.shape)
    assert row["heldout_worst"] == (pytest.approx(vals.max()), k, s)
    assert row["train"]["mean"] == 2.0 and row["train"]["std"] == pytest.approx(1.0)
    fd = protocol_table({k: v for k, v in runs.items() if "fold" in k}, "final_distance")[("esl_cv", "Sshape")]
    assert fd["heldout"]["mean"] == pytest.approx(10 * per_seed.mean())
    assert f"{per_seed.mean():.2f} ± {per_seed.std(ddof=1):.2f}" in format_protocol_table(protocol_table(runs), ("Sshape",))
    with pytest.raises(InvalidConfigError, match="metric 'bogus'"):
        protocol_table(runs, "bogus")


def test_a_run_in_two_summaries_with_different_values_is_refused_unless_replaced(tmp_path, capsys):
    from eval.protocols import main
    from esl_mjx.errors import RunFileError
    from esl_mjx.report.protocols import load_summaries

    run = {"frechet_mean": 2.0, "frechet_per_demo": [2.0]}
    a, b, same = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "same.json"
    a.write_text(json.dumps({"ff/Sshape/fold0_seed0": run, "ff/Sshape/fold1_seed0": run}))
    b.write_text(json.dumps({"ff/Sshape/fold0_seed0": {**run, "frechet_mean": 3.0}}))
    same.write_text(json.dumps({"ff/Sshape/fold1_seed0": run}))
    assert load_summaries([a, same])["ff/Sshape/fold1_seed0"] == run  # the same values twice: one run
    with pytest.raises(RunFileError, match=r"'ff/Sshape/fold0_seed0' differs between .*a\.json and .*b\.json"):
        load_summaries([a, b])
    with pytest.raises(RunFileError, match="differs"):
        load_summaries([b, a])  # whichever comes last
    kept = load_summaries([a], replace=[b])
    assert kept["ff/Sshape/fold0_seed0"]["frechet_mean"] == 3.0 and kept["ff/Sshape/fold1_seed0"] == run
    other = tmp_path / "other.json"  # runs of other variants are neither read nor compared
    other.write_text(json.dumps({"ff/Sshape/fold1_seed0": run, "esl/Sshape/fold0_seed0": {**run, "frechet_mean": 9.0}}))
    esl = tmp_path / "esl.json"
    esl.write_text(json.dumps({"esl/Sshape/fold0_seed0": run}))
    assert load_summaries([other, esl], variants=("ff",)) == {"ff/Sshape/fold1_seed0": run}
    with pytest.raises(RunFileError, match="differs"):
        load_summaries([other, esl])
    assert main([str(a), str(b)]) == 2 and "differs between" in capsys.readouterr().err
    assert main([str(a), "--replace", str(b), "--shapes", "S"]) == 0 and "| ff | 2.50 (1 seed)" in capsys.readouterr().out


def test_push_metrics_of_both_push_times_and_a_run_without_them():
    from esl_mjx.errors import RunFileError
    from esl_mjx.report.protocols import protocol_table

    def run(k):
        by = {f"r5_q{q}": {"rho_tail_median": k + q / 100, "rho_end_median": 2 * k, "pushed_frechet_median": 3 * k}
              for q in (5, 10)}
        return {"frechet_mean": 1.0, "push": {"after": [5, 10], "by": by}}

    runs = {f"esl/Sshape/fold{k}_seed0": run(k) for k in range(3)}
    assert protocol_table(runs, "push_tail")[("esl", "Sshape")]["heldout"]["mean"] == pytest.approx(1.05)
    assert protocol_table(runs, "push_tail_half")[("esl", "Sshape")]["heldout"]["mean"] == pytest.approx(1.10)
    assert protocol_table(runs, "push_end_half")[("esl", "Sshape")]["heldout"]["mean"] == pytest.approx(2.0)
    runs["esl/Sshape/fold3_seed0"] = {"frechet_mean": 1.0, "shape": "Sshape", "seed": 0}
    with pytest.raises(RunFileError, match="no push metrics"):
        protocol_table(runs, "push_frechet_half")


def test_paired_against_a_template_by_shape_on_the_command_line(tmp_path, capsys):
    """Shape by shape differences of held-out fold means; the CI is checked against a by-hand bootstrap."""
    from eval.protocols import main
    from esl_mjx.sim.paired import paired_difference

    model = {"S": [2.0, 4.0], "C": [1.0, 1.0], "L": [6.0, 2.0]}  # two folds per shape
    ref = {"S": [2.5], "C": [2.0], "L": [3.0]}
    names = {"S": "Sshape", "C": "CShape", "L": "LShape"}
    runs = {f"{v}/{names[s]}/fold{k}_seed0": {"frechet_mean": x}
            for v, table in (("esl_cv", model), ("inner_prior", ref)) for s, xs in table.items() for k, x in enumerate(xs)}
    f = tmp_path / "s.json"
    f.write_text(json.dumps(runs))
    assert main(["--paired", "inner_prior", "--variants", "esl_cv", "--shapes", "S,C,L", str(f)]) == 0
    want = paired_difference([2.5, 2.0, 3.0], [3.0, 1.0, 4.0], 10000)
    lo, hi = want["ci"]
    assert f"| esl_cv | 3 | 2.67 | 2.50 | +0.17 | [{lo:+.2f}, {hi:+.2f}] | 1 |" in capsys.readouterr().out
    assert main(["--paired", "shifted_mean", "--variants", "esl_cv", str(f)]) == 2
    assert "--paired 'shifted_mean': no held-out runs" in capsys.readouterr().err
