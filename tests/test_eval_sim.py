"""eval.sim (esl_mjx.sim.evaluation): labels by model + mode, scores against esl_mjx.data.metrics on the same
traces, JSON + PNG, runs of the old layout still read."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa, metrics
from esl_mjx.learn.run_dir import load_policy
from esl_mjx.sim import closed_loop as sim_loop
from esl_mjx.sim import evaluation as eval_sim
from esl_mjx.sim import pipeline as sim
from esl_mjx.sim.point_writer import PointWriter
from esl_mjx.sim.programs import SimPrograms
from eval import sim as eval_sim_cli
from train.configs.sim import default_config

E2E = "ESL (end to end, lr 0.0001)"  # the label carries the fine-tune's peak learning rate
SMALL = dict(n_nodes=64, points=49, batch=4, eval_noise=(0.0,), eval_points=49, noise=0.1)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    programs = SimPrograms(PointWriter())
    root = tmp_path_factory.mktemp("runs")
    kin, e2e, ff = root / "kin", root / "e2e", root / "ff"
    sim.train_and_evaluate(default_config(mode="kinematic", lasa_steps=20, **SMALL), kin, programs=programs,
                           progress=False)
    sim.train_and_evaluate(default_config(steps=2, init_run=str(kin), **SMALL), e2e, programs=programs, progress=False)
    sim.train_and_evaluate(default_config(model="ff", mode="kinematic", lasa_steps=20, **SMALL), ff, programs=programs,
                           progress=False)
    return programs, kin, e2e, ff


def test_labels(runs):
    _, kin, e2e, ff = runs
    assert eval_sim.run_label(kin) == ("ESL (kinematic)", "kinematic")
    assert eval_sim.run_label(e2e) == (E2E, "end_to_end")
    assert eval_sim.run_label(ff) == ("FF", "kinematic")


def test_scores_match_metrics_on_the_same_traces(runs, tmp_path):
    programs, kin, e2e, ff = runs
    noise, points, repeats = [0.0, 0.3], 49, 2
    res = eval_sim.evaluate_runs([kin, e2e, ff], "S", noise, repeats, points, programs, seed=5)
    env = programs.writer
    assert set(res) == {"ESL (kinematic)", E2E, "FF"}
    data = lasa.load("S")
    policy, params, _ = load_policy(kin)
    demos = data.pos.astype(np.float32)[:, :points]
    idx = np.tile(np.arange(7), repeats)
    keys = jax.random.split(jax.random.fold_in(jax.random.key(5), 1), len(idx))  # sigma index 1
    tr = sim_loop.make_closed_loop(policy, env, 1)(params, env.params(0.3), keys, jnp.asarray(demos[idx, 0]))
    fr = np.array([float(metrics.frechet(tr.pen[i], demos[j])) for i, j in enumerate(idx)])
    jerk = np.mean([float(metrics.mean_squared_jerk(tr.pen[i], data.dt)) for i in range(len(idx))])
    got = res["ESL (kinematic)"]["0.3"]
    np.testing.assert_allclose(got["frechet_mean"], fr.mean(), rtol=1e-4)
    np.testing.assert_allclose(got["frechet_std"], fr.std(), rtol=1e-3)
    np.testing.assert_allclose(got["jerk"], jerk, rtol=1e-3)
    assert got["frechet_mean"] != res["ESL (kinematic)"]["0"]["frechet_mean"] and got["diverged_arms"] == 0
    eval_sim.plot_robustness(res, tmp_path / "r.png", "Sshape")
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_writes_json_and_png(runs, tmp_path, monkeypatch):
    programs, kin, e2e, _ = runs
    monkeypatch.setattr("esl_mjx.sim.writer.build_writer", lambda xml=None: programs.writer)
    rc = eval_sim_cli.main(["--runs", str(kin), str(e2e), "--shape", "S", "--noise", "0,0.2", "--workdir",
                        str(tmp_path), "--repeats", "1", "--points", "49"])
    assert rc == 0
    out = json.loads((tmp_path / "sim_eval.json").read_text())
    assert out["noise"] == [0.0, 0.2] and set(out["results"][E2E]) >= {"0", "0.2", "runs"}
    assert (tmp_path / "sim_robustness.png").is_file()
    # --merge: results of separate evaluations combined into one file and one plot
    rc = eval_sim_cli.main(["--runs", str(runs[3]), "--shape", "S", "--noise", "0,0.2", "--workdir", str(tmp_path / "ff"),
                        "--repeats", "1", "--points", "49"])
    assert rc == 0
    rc = eval_sim_cli.main(["--merge", str(tmp_path / "sim_eval.json"), str(tmp_path / "ff" / "sim_eval.json"), "--shape",
                        "S", "--noise", "0,0.2", "--workdir", str(tmp_path / "merged")])
    merged = json.loads((tmp_path / "merged" / "sim_eval.json").read_text())
    assert rc == 0 and set(merged["results"]) == {"ESL (kinematic)", E2E, "FF"}
    assert merged["results"]["FF"] == json.loads((tmp_path / "ff" / "sim_eval.json").read_text())["results"]["FF"]
    assert eval_sim_cli.main(["--merge", str(tmp_path / "sim_eval.json"), "--shape", "C", "--workdir",
                          str(tmp_path / "m2")]) == 2  # another shape: refused
    assert eval_sim_cli.main(["--runs", str(kin), "--shape", "S", "--noise", "0,-1", "--workdir", str(tmp_path)]) == 2


def test_end_to_end_run_keeps_its_lowest_loss_parameters(runs):
    # train.sim --mode end_to_end keeps the parameters of its lowest training-batch loss in
    # best_checkpoint/ (step 0 = the kinematic policy) and load_policy restores those.
    from esl_mjx.learn.run_dir import checkpoint_tree
    from esl_mjx.run.checkpoint_store import CheckpointStore
    from esl_mjx.run.run_dir import BEST_CHECKPOINT
    from esl_mjx.learn.training import init_train_state
    _, kin, e2e, _ = runs
    m = json.loads((e2e / "metrics.json").read_text())
    hist = m["loss_history"]
    assert m["selected"]["step"] == int(np.argmin(hist)) and m["selected"]["loss"] == pytest.approx(min(hist))
    policy, params, cfg = load_policy(e2e)
    store = CheckpointStore(e2e, subdir=BEST_CHECKPOINT)
    best = store.restore(checkpoint_tree(init_train_state(cfg, params["trainable"]), params["norm"]))
    store.close()
    for a, b in zip(jax.tree.leaves(params["trainable"]), jax.tree.leaves(best["state"].trainable)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    if m["selected"]["step"] == 0:  # selected the start: the kinematic policy's parameters
        _, kin_params, _ = load_policy(kin)
        for a, b in zip(jax.tree.leaves(params["trainable"]), jax.tree.leaves(kin_params["trainable"])):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_diverged_arms_are_not_scored(runs):
    """A diverged arm is counted, not scored; when every arm diverges there is no score at all (not the
    Fréchet of placeholder traces, which is identical at every sigma)."""
    programs, kin, _, _ = runs
    policy, params, cfg = load_policy(kin)
    data = lasa.load("S")
    demos = data.pos.astype(np.float32)[:, :49].copy()
    ok = eval_sim.evaluate_policy(policy, params, cfg, programs, demos, data.dt, [0.0], points=49)["0"]
    demos[3] += np.array([5000.0, 0.0], np.float32)  # the point writer blows up from there
    part = eval_sim.evaluate_policy(policy, params, cfg, programs, demos, data.dt, [0.0], points=49)["0"]
    assert part["diverged_arms"] == 1 and len(part["frechet"]) == 6
    np.testing.assert_allclose(part["frechet"], np.delete(ok["frechet"], 3), rtol=1e-5)
    gone = eval_sim.evaluate_policy(policy, params, cfg, programs, demos + 5000.0, data.dt, [0.0], points=49)["0"]
    assert gone["diverged_arms"] == gone["arms"] == 7
    assert gone["frechet"] == [] and gone["frechet_mean"] is None and gone["jerk"] is None
    assert eval_sim.format_level(gone) == "all diverged"


def test_off_board_arms_are_scored_and_counted(runs):
    """An arm that left the board has a real trace: it is scored (its Fréchet is its drawing) and
    counted; frechet_on_board_mean is the mean without it."""
    programs, kin, _, _ = runs
    policy, params, cfg = load_policy(kin)
    data = lasa.load("S")
    demos = data.pos.astype(np.float32)[:, :49].copy()
    demos[3] += np.array([0.0, 5000.0], np.float32)  # the point writer flags this start unreachable
    got = eval_sim.evaluate_policy(policy, params, cfg, programs, demos, data.dt, [0.0], points=49)["0"]
    assert got["diverged_arms"] == 0 and got["unreachable_arms"] == 1 and len(got["frechet"]) == 7
    assert got["on_board"] == [True] * 3 + [False] + [True] * 3
    fr = np.asarray(got["frechet"])
    np.testing.assert_allclose(got["frechet_mean"], fr.mean(), rtol=1e-6)
    np.testing.assert_allclose(got["frechet_on_board_mean"], np.delete(fr, 3).mean(), rtol=1e-6)
    assert fr[3] > 10 * np.delete(fr, 3).max()
    assert eval_sim.format_level(got).endswith("(1 off board)")


def _to_old_layout(src, dst):
    """A copy of a sim run in the layout train.sim wrote before the one run layout: the policy's
    RunConfig in config.json (a kinematic run's LASA files at the top), the sim's knobs in
    sim_config.json (flat, with model / shape / seed), the scores in sim_metrics.json."""
    import shutil

    shutil.copytree(src, dst)
    sim_cfg = json.loads((dst / "config.json").read_text())
    run = sim_cfg.pop("run")
    old = dict(model=run["model"], shape=run["shape"], seed=run["seed"], lasa_steps=None, n_nodes=None, **sim_cfg)
    (dst / "metrics.json").rename(dst / "sim_metrics.json")
    if (dst / "lasa").is_dir():  # kinematic: the LASA run was the run directory itself
        shutil.rmtree(dst / "tb", ignore_errors=True)  # then it had the LASA run's TensorBoard only
        for f in (dst / "lasa").iterdir():
            f.rename(dst / f.name)
        (dst / "lasa").rmdir()
    else:
        (dst / "config.json").write_text(json.dumps(run))
    (dst / "sim_config.json").write_text(json.dumps(old))
    return dst


def test_runs_of_the_old_layout_still_read(runs, tmp_path, capfd):
    programs, kin, e2e, _ = runs
    old_kin, old_e2e = _to_old_layout(kin, tmp_path / "old_kin"), _to_old_layout(e2e, tmp_path / "old_e2e")
    assert not (old_kin / "lasa").exists() and json.loads((old_kin / "config.json").read_text())["model"] == "esl"
    for new, old in ((kin, old_kin), (e2e, old_e2e)):
        assert eval_sim.run_label(old) == eval_sim.run_label(new)
        _, p_new, c_new = load_policy(new)
        _, p_old, c_old = load_policy(old)
        assert c_old == c_new
        for a, b in zip(jax.tree.leaves(p_new), jax.tree.leaves(p_old)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    err = [ln for ln in capfd.readouterr().err.splitlines() if "old layout" in ln]
    assert len(err) == 2 and "sim_config.json" in err[0]  # one line per old run loaded
    new_res = eval_sim.evaluate_runs([kin, e2e], "S", [0.2], 1, 49, programs, seed=3)
    old_res = eval_sim.evaluate_runs([old_kin, old_e2e], "S", [0.2], 1, 49, programs, seed=3)
    for label in new_res:
        assert old_res[label]["0.2"] == new_res[label]["0.2"]


def test_train_sim_resumes_an_old_end_to_end_run_and_refuses_an_old_kinematic_one(runs, tmp_path, capfd):
    from esl_mjx.errors import WorkdirError

    programs, kin, e2e, _ = runs
    old_e2e = _to_old_layout(e2e, tmp_path / "old_e2e")
    cfg = default_config(steps=3, init_run=str(kin), **SMALL)
    with pytest.raises(WorkdirError, match="batch=4, not 8"):
        sim.train_and_evaluate(dataclasses.replace(cfg, batch=8), old_e2e, programs=programs, progress=False)
    m = sim.train_and_evaluate(cfg, old_e2e, programs=programs, progress=False)
    assert m["steps"] == 3 and m["loss_history"][:2] == json.loads((e2e / "metrics.json").read_text())["loss_history"]
    assert "older train.sim" in capfd.readouterr().err
    assert json.loads((old_e2e / "config.json").read_text())["run"]["reservoir"]["n_nodes"] == 64  # the new layout
    with pytest.raises(WorkdirError, match="kinematic sim run of the old layout"):
        sim.train_and_evaluate(default_config(mode="kinematic", lasa_steps=20, **SMALL), _to_old_layout(
            kin, tmp_path / "old_kin"), programs=programs, progress=False)


def test_the_workdir_rule_of_a_sim_run(runs, tmp_path):
    """A rerun may change MAY_DIFFER (when and how long it trains, how it is scored) and the LASA steps;
    anything else, the policy's config included, is refused before any compute, naming the field."""
    import shutil

    from esl_mjx.errors import RunFileError, WorkdirError
    from esl_mjx.sim.run_dir import prepare_run_dir, MAY_DIFFER

    _, kin, e2e, _ = runs
    stored = sim.resolve_run(default_config(steps=2, init_run=str(kin), **SMALL))
    wd = tmp_path / "e2e"
    shutil.copytree(e2e, wd)
    assert "steps" in MAY_DIFFER and "deadline" in MAY_DIFFER
    prepare_run_dir(wd, dataclasses.replace(stored, steps=9, deadline=1.0, eval_noise=(0.3,)))
    with pytest.raises(WorkdirError, match=r"noise: 0.1 -> 0.2"):
        prepare_run_dir(wd, dataclasses.replace(stored, noise=0.2))
    run = stored.run
    with pytest.raises(WorkdirError, match=r"run.reservoir.n_nodes: 64 -> 65"):
        prepare_run_dir(wd, dataclasses.replace(stored, run=dataclasses.replace(
            run, reservoir=dataclasses.replace(run.reservoir, n_nodes=65))))
    prepare_run_dir(wd, dataclasses.replace(stored, run=dataclasses.replace(
        run, optimiser=dataclasses.replace(run.optimiser, steps=99))))
    (wd / "config.json").write_text((wd / "config.json").read_text()[:40])  # cut
    with pytest.raises(RunFileError, match="e2e/config.json is not valid JSON"):
        load_policy(wd)
    with pytest.raises(RunFileError, match="e2e/config.json"):
        eval_sim.run_label(wd)


def test_policies_drawn_together_score_as_each_alone(runs, tmp_path):
    """evaluate_policies (one stacked program per architecture) gives each policy evaluate_policy's
    record: the same keys, starts and arms; two ESL seeds whose ELL widths differ exercise the padding."""
    from esl_mjx.models.reservoir import set_matvec_backend

    programs, kin, e2e, ff = runs
    kin1 = tmp_path / "kin1"
    sim.train_and_evaluate(default_config(mode="kinematic", lasa_steps=20, seed=1, **SMALL), kin1, programs=programs,
                           progress=False)
    data = lasa.load("S")
    loaded = [load_policy(r) for r in (kin, ff, kin1, e2e)]
    items = [(p, params, cfg, seed) for (p, params, cfg), seed in zip(loaded, (3, 3, 4, 3))]
    widths = {x.shape[-1] for _, params, cfg, _ in items if cfg.model == "esl"
              for path, x in jax.tree_util.tree_flatten_with_path(params["fixed"])[0]
              if "'indices'" in jax.tree_util.keystr(path)}
    assert len(widths) == 2
    together = eval_sim.evaluate_policies(items, programs, data.pos[:2], data.dt, [0.0, 0.3], repeats=2, points=49,
                                          per_arm=True)
    old = set_matvec_backend("gather")
    try:
        alone = [eval_sim.evaluate_policy(p, params, cfg, programs, data.pos[:2], data.dt, [0.0, 0.3], 2, 49, seed,
                                          per_arm=True) for p, params, cfg, seed in items]
    finally:
        set_matvec_backend(old)
    assert [set(t) for t in together] == [{"0", "0.3"}] * 4
    for t, a in zip(together, alone):
        for level in ("0", "0.3"):
            x, y = t[level], a[level]
            assert (x["arms"], x["diverged_arms"], x["on_board"]) == (y["arms"], y["diverged_arms"], y["on_board"])
            np.testing.assert_allclose(x["per_arm"]["frechet"], y["per_arm"]["frechet"], rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(x["jerk"], y["jerk"], rtol=1e-4)
    assert together[0]["0.3"]["frechet"] != together[2]["0.3"]["frechet"]  # the seeds' own policies and keys
