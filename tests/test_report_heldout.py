"""The 30-shape held-out table and its bar (esl_mjx.report.shapes_table), the demo-only held-out
references (studies.heldout_floor) and the floor file's rows (esl_mjx.report.heldout_floor), and their
command lines."""

import pathlib
import json
import itertools

import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.metrics import frechet
from esl_mjx.report.protocols import protocol_table
from esl_mjx.report.shapes_table import format_shapes_table, shape_bar
from studies.heldout_floor.references import fold_references


def _summary(values):
    """{variant/shape/fold<k>_seed0: {"frechet_mean": v}} from {(variant, shape): [7 fold values]}."""
    return {f"{v}/{s}/fold{k}_seed0": {"frechet_mean": float(x)} for (v, s), xs in values.items() for k, x in enumerate(xs)}


def test_shape_bar_against_a_hand_count():
    rng = np.random.default_rng(0)
    vals = {(v, s): rng.uniform(1, 9, 7) for v in ("esl_cv", "ff", "ff_ens") for s in ("A", "B", "C", "D")}
    bar = shape_bar(protocol_table(_summary(vals)), "esl_cv", "ff", "ff_ens")
    wins = [s for s in "ABCD" if vals[("esl_cv", s)].mean() <= min(vals[("ff", s)].mean(), vals[("ff_ens", s)].mean())]
    assert bar["wins"] == wins
    for s in "ABCD":
        assert bar["worst_ratio"][s] == pytest.approx(vals[("esl_cv", s)].max() / vals[("ff", s)].max())
    assert bar["ratio_ok"] == [s for s in "ABCD" if bar["worst_ratio"][s] <= 2]
    text = format_shapes_table(protocol_table(_summary(vals)), ["esl_cv", "ff", "ff_ens"])
    assert f"held out on {len(wins)} of 4 shapes" in text
    assert f"| A | {vals[('esl_cv', 'A')].mean():.2f} / {vals[('esl_cv', 'A')].max():.2f} |" in text


def test_shape_missing_a_model_is_left_out_of_the_bar():
    vals = {("esl_cv", "A"): [1.0] * 7, ("ff", "A"): [2.0] * 7, ("ff_ens", "A"): [3.0] * 7, ("esl_cv", "B"): [1.0] * 7}
    assert shape_bar(protocol_table(_summary(vals)), "esl_cv", "ff", "ff_ens")["shapes"] == ["A"]


def test_heldout_references_of_a_real_shape_against_a_python_loop():
    pos = lasa.load("LShape").pos[:4, ::20]  # 4 demos, 50 points: the loop stays cheap
    ref = fold_references(pos, 3)
    mixes = [float(frechet(w * pos[i] + (1 - w) * pos[j], pos[3]))
             for i, j in itertools.combinations(range(3), 2) for w in np.linspace(0, 1, 11)]
    assert ref["pair_mix_oracle"] == pytest.approx(min(mixes), rel=1e-5)
    assert ref["nearest_other"] == pytest.approx(min(float(frechet(pos[j], pos[3])) for j in range(3)), rel=1e-5)
    assert ref["mean_of_others"] == pytest.approx(float(frechet(pos[:3].mean(0), pos[3])), rel=1e-5)
    assert ref["pair_mix_oracle"] <= ref["nearest_other"]  # w in {0, 1} is a single demo


def test_start_predictors_against_a_search_over_the_segment():
    """The closed-form pair and weight against a dense search of w, the shifts against their formula."""
    pos = lasa.load("CShape").pos[:, ::20]  # 7 demos, 50 points
    k, rest = 2, [0, 1, 3, 4, 5, 6]
    s = pos[k, 0]
    ws = np.linspace(0, 1, 20001)
    dist = {(i, j): np.linalg.norm(ws[:, None] * pos[i, 0] + (1 - ws[:, None]) * pos[j, 0] - s, axis=1)
            for i, j in itertools.combinations(rest, 2)}
    (i, j), d = min(dist.items(), key=lambda kv: kv[1].min())
    w = ws[d.argmin()]
    ref = fold_references(pos, k)
    assert ref["start_pair"] == pytest.approx(float(frechet(w * pos[i] + (1 - w) * pos[j], pos[k])), rel=1e-3)
    tau = np.arange(50)[:, None] / 49
    mean = pos[rest].mean(0)
    assert ref["shifted_mean"] == pytest.approx(float(frechet(mean + (1 - tau) * (s - mean[0]), pos[k])), rel=1e-5)
    n = rest[int(np.argmin([np.linalg.norm(pos[r, 0] - s) for r in rest]))]
    assert ref["shifted_nearest"] == pytest.approx(float(frechet(pos[n] + (1 - tau) * (s - pos[n, 0]), pos[k])), rel=1e-5)
    assert ref["shifted_mean"] != pytest.approx(ref["mean_of_others"], rel=1e-3)  # the shift does something here


def test_heldout_floor_cli_writes_reads_and_refuses(tmp_path, capsys):
    from studies.heldout_floor.__main__ import main

    out = tmp_path / "floor.json"
    assert main(["--shapes", "Omega", "--out", str(out)]) == 2
    assert not out.exists() and "Omega" in capsys.readouterr().err
    refs = {"LShape": {k: {"per_fold": [1.0], "mean": m} for k, m in
                       (("pair_mix_oracle", 2.0), ("nearest_other", 3.0), ("mean_of_others", 4.0))}}
    out.write_text(json.dumps(refs))
    summ = tmp_path / "s.json"
    summ.write_text(json.dumps(_summary({("esl_cv", "LShape"): [3.0] * 7})))
    assert main(["--read", str(out), "--against", str(summ)]) == 0
    assert "| LShape | 2.00 | 3.00 | 4.00 | 3.00 | 1.50 | 2.40 |" in capsys.readouterr().out


def test_sweep_of_every_shape_is_shape_major_and_light(monkeypatch, tmp_path):
    import train.sweep as sweep

    seen = {}
    monkeypatch.setattr(sweep, "run_sweep", lambda runs, wd, jobs=1: seen.update(runs) or {})
    sweep.main(["--variants", "esl_cv,ff", "--shapes", "all", "--folds", "0,1", "--workdir", str(tmp_path), "--light-eval"])
    names = list(seen)
    assert len(names) == 30 * 2 * 2 and {n.split("/")[1] for n in names} == set(lasa.SHAPES)
    assert names[:4] == [f"{v}/{lasa.SHAPES[0]}/fold{k}_seed0" for k in (0, 1) for v in ("esl_cv", "ff")]
    cfg = seen[names[0]]
    ev = cfg.evaluation
    assert (ev.noise_scales, ev.noise_repeats, ev.latency_repeats, cfg.protocol, cfg.fold) == ((0.0,), 1, 1, "heldout", 0)


def test_sweep_rotates_one_fold_per_shape(monkeypatch, tmp_path):
    import train.sweep as sweep

    seen = {}
    monkeypatch.setattr(sweep, "run_sweep", lambda runs, wd, jobs=1: seen.update(runs) or {})
    sweep.main(["--variants", "esl_cv", "--shapes", "all", "--folds", "rotate", "--workdir", str(tmp_path)])
    assert list(seen) == [f"esl_cv/{s}/fold{i % 7}_seed0" for i, s in enumerate(lasa.SHAPES)]
    assert [c.fold for c in seen.values()] == [i % 7 for i in range(30)]
    seen.clear()
    sweep.main(["--variants", "esl_cv", "--shapes", "Worm,Angle", "--folds", "rotate", "--workdir", str(tmp_path)])
    assert list(seen) == [f"esl_cv/Worm/fold{lasa.SHAPES.index('Worm') % 7}_seed0", "esl_cv/Angle/fold0_seed0"]
    assert sweep.main(["--variants", "esl_cv", "--folds", "7", "--workdir", str(tmp_path)]) == 2


def test_train_protocol_rows_per_shape():
    runs = {f"{v}/{s}/train_seed{k}": {"frechet_mean": x + k} for v, s, x in (("esl", "A", 1.0), ("ff", "A", 3.0),
                                                                           ("esl", "B", 2.0)) for k in (0, 1)}
    text = format_shapes_table(protocol_table(runs), ["esl", "ff"], protocol="train")
    assert "| A | 1.50 ± 0.71 | 3.50 ± 0.71 |" in text and "| B | 2.50 ± 0.71 | - |" in text  # std ddof 1
    assert "| **median** | 2.00 | 3.50 |" in text and "| **mean over shapes** | 2.00 | 3.50 |" in text
    assert "| **lowest on (of 1 shapes)** | 1 | 0 |" in text and "(2 shapes; seeds per cell: 2)" in text
    one = format_shapes_table(protocol_table({"esl/A/train_seed0": {"frechet_mean": 1.0}}), ["esl"], protocol="train")
    assert "| A | 1.00 |" in one  # one seed: no std


def test_protocols_cli_per_run_table_and_flags_without_warm_start(capsys):
    """--per-run prints one row per held-out run from a committed summary; --per-run or --training-demos
    without --warm-start is one line naming the flag, exit 2."""
    from esl_mjx.run.cli import run_cli
    from eval.protocols import main

    data = str(pathlib.Path(__file__).resolve().parents[1] / "docs/data/protocols/vp_folds036_seed0_cpu.json")
    assert run_cli(main, ["--warm-start", "--per-run", data]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| esl_vp/")]
    assert len(rows) == 9 and rows[0].startswith("| esl_vp/Sshape/fold0_seed0 | 3.05 -> 2.55 (-16%)")
    for flag in ("--per-run", "--training-demos"):
        assert run_cli(main, [flag, data]) == 2
        assert f"{flag} needs --warm-start" in capsys.readouterr().err


def test_per_shape_table_takes_the_start_predictors_as_columns(tmp_path, capsys):
    from eval.protocols import main
    from esl_mjx.run.cli import run_cli

    floor = tmp_path / "floor.json"
    preds = {"shifted_mean": [1, 2, 3, 4, 5, 6, 7.5], "start_pair": [2.9] * 7, "shifted_nearest": [9.0] * 7,
             "inner_prior": [3.5] * 7}
    floor.write_text(json.dumps({"LShape": {"pair_mix_oracle": {"per_fold": [1.0] * 7, "mean": 1.0},
                                            **{k: {"per_fold": v, "mean": float(np.mean(v))} for k, v in preds.items()}}}))
    summ = tmp_path / "s.json"
    summ.write_text(json.dumps(_summary({(v, "LShape"): [x] * 7 for v, x in (("esl_cv", 3.0), ("ff", 5.0), ("ff_ens", 6.0))})))
    main(["--per-shape", "--shapes", "L", "--floor", str(floor), "--variants", "esl_cv,ff,shifted_mean", str(summ)])
    out = capsys.readouterr().out
    assert f"| LShape | 3.00 / 3.00 | 5.00 / 5.00 | {np.mean([1, 2, 3, 4, 5, 6, 7.5]):.2f} / 7.50 |" in out
    # start_pair's 2.9 is the best prior, below the ESL's 3.0 (the shifted mean's 4.07 is not)
    assert "esl_cv ≤ the best of start_pair, shifted_mean, shifted_nearest held out on 0 of 1 shapes; not on: LShape." in out
    assert "esl_cv ≤ inner_prior held out on 1 of 1 shapes; not on: none." in out  # 3.0 against the chosen 3.5
    assert run_cli(main, ["--floor", str(floor), str(summ)]) == 2  # --floor needs --per-shape
    assert "--floor" in capsys.readouterr().err


def test_inner_prior_is_the_predictor_a_loop_over_inner_folds_picks():
    """choose_start_predictor against a loop over the training demos, each drawn from the others; and
    fold_references' inner_prior is the chosen predictor's held-out score."""
    from esl_mjx.report.heldout_floor import START_PREDICTORS
    from studies.heldout_floor.references import choose_start_predictor, start_predictions
    pos = lasa.load("Multi_Models_1").pos[:, ::20]  # 7 demos of different strokes: the mean is a poor guess there
    k = 4
    train = np.delete(pos, k, axis=0)
    inner = {name: np.mean([float(frechet(start_predictions(np.delete(train, i, axis=0), train[i, 0])[name], train[i]))
                            for i in range(len(train))]) for name in START_PREDICTORS}
    want = min(inner, key=inner.get)
    assert sorted(inner.values())[1] > 1.2 * inner[want]  # a clear choice, not a tie
    assert want != START_PREDICTORS[0] and choose_start_predictor(train) == want
    ref = fold_references(pos, k)
    assert ref["inner_prior"] == ref[want]
