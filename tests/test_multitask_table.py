"""Table 2 on both protocols from gathered per-run JSON: synthetic records against means worked by hand,
the bar line, and the gatherer on a folder of run files (folds one by one, a 7-fold mean skipped)."""

import json

import pytest

from esl_mjx.data import lasa
from esl_mjx.errors import InvalidConfigError
from esl_mjx.report.heldout_floor import INNER_PRIOR
from esl_mjx.report.multitask_protocols import gather_runs, prior_rows, protocol_rows, protocols_text, read_gathered
from eval import table_multi

PAPER = list(lasa.PAPER_SHAPES)


def _rec(model, protocol, seed, fold, fr, ws=None, on_train=None, steps=None):
    return {"model": model, "seed": seed, "protocol": protocol, "fold": fold, "frechet_mean": fr,
            "training_demos_frechet_mean": on_train, "warm_start_frechet": None if ws is None else ws - 1,
            "warm_start_scored_frechet": ws, "bptt_steps": steps, "latency_ms": 2.0, "device": "H100", "set": "paper"}


def _records():
    recs = [_rec("esl", "heldout", 0, k, 1.0 + k, ws=2.0 + k, on_train=0.5, steps=100 * k) for k in range(7)]
    recs += [_rec("ff", "heldout", 0, k, 5.0, on_train=3.0) for k in range(7)]
    recs += [_rec("esl", "train", s, None, 1.0 + s, ws=3.0, steps=200) for s in range(3)]
    recs += [_rec("esn", "train", 0, None, 9.0)]
    return recs


@pytest.fixture
def data_file(tmp_path):
    path = tmp_path / "heldout.json"
    path.write_text(json.dumps({"runs": _records()}))
    return path


def test_rows_are_the_hand_computed_means(data_file):
    rows = {r[0]: r for r in protocol_rows(read_gathered([data_file]))}
    esl, ws = rows["ESL (warm start + BPTT)"], rows["ESL warm start (0 BPTT steps)"]
    # train protocol: seeds 1, 2, 3 -> 2.00 ± std([1, 2, 3]) = 0.82; held out: folds 1..7 -> 4.00 ± 2.00, worst 7
    assert esl[1:6] == ["4.19", "2.00 ± 0.82 (3)", "4.00 ± 2.00 (7 runs, 1 seed)", "7.00", "0.50"]
    assert esl[6:] == ["300 / 200", "2.00"]  # median BPTT steps (held out: 0, 100 .. 600; train: 200 x 3), latency
    # the warm start of the same runs: train 3.00 (std 0), held out 2..8 -> 5.00, on its training demos 1..7 -> 4.00
    assert ws[2:6] == ["3.00 ± 0.00 (3)", "5.00 ± 2.00 (7 runs, 1 seed)", "8.00", "4.00"] and ws[6] == "0"
    assert rows["FF"][2:6] == ["not run", "5.00 ± 0.00 (7 runs, 1 seed)", "5.00", "3.00"]
    assert rows["ESN"][2:4] == ["9.00 ± 0.00 (1)", "not run"] and rows["FF + Ensemble"][2] == "not run"
    # the paper's column is its 10 letters' Table 2: none for another shape set
    other = {r[0]: r for r in protocol_rows([{**r, "set": "all"} for r in _records()], "all")}
    assert other["ESN"][1:3] == ["-", "9.00 ± 0.00 (1)"] and rows["ESN"][1] == "10.52"


def test_bar_line_and_cli(data_file, capsys):
    text = protocols_text(read_gathered([data_file]))
    assert "held-out ESL 4.00 vs FF 5.00 and its warm start 5.00: **met**." in text
    worse = [r if r["model"] != "ff" else {**r, "frechet_mean": 3.0} for r in _records()]
    assert "**not met** (below FF: False; below its warm start: True)" in protocols_text(worse)
    table_multi.main(["--data", str(data_file)])
    assert "| ESL (warm start + BPTT) | 4.19 | 2.00 ± 0.82 (3) |" in capsys.readouterr().out


def _floor():
    """Fold k of shape i scores i + k for every predictor; the inner prior 10 x that on the last shape."""
    floor = {s: {n: {"per_fold": [float(i + k) for k in range(7)]} for n in (INNER_PRIOR, "shifted_mean")}
             for i, s in enumerate(PAPER)}
    floor[PAPER[-1]][INNER_PRIOR]["per_fold"] = [10.0 * (len(PAPER) - 1 + k) for k in range(7)]
    return floor


def test_prior_rows_average_shapes_then_folds():
    n = len(PAPER)
    rows = prior_rows(_floor(), "paper", [1, 3])
    # shifted mean: fold k is the mean of i + k over shapes i = (n - 1) / 2 + k; folds 1, 3
    mean = (n - 1) / 2
    assert rows[1][3] == f"{mean + 2:.2f} ± 1.00 (2 folds, no seed)" and rows[1][4] == f"{mean + 3:.2f}"
    # inner prior: the last shape 10 x, so fold k's mean is ((n - 2)(n - 1) / 2 + (n - 1) k + 10 (n - 1 + k)) / n
    fold = [((n - 2) * (n - 1) / 2 + (n - 1) * k + 10 * (n - 1 + k)) / n for k in (1, 3)]
    assert rows[0][3].startswith(f"{sum(fold) / 2:.2f} ± {abs(fold[1] - fold[0]) / 2:.2f}")
    with pytest.raises(InvalidConfigError, match="no shape 'Sshape'"):
        prior_rows({s: v for s, v in _floor().items() if s != "Sshape"}, "paper", [0])


def test_floor_rows_and_line_in_the_cli(data_file, tmp_path, capsys):
    floor = tmp_path / "floor.json"
    floor.write_text(json.dumps(_floor()))
    table_multi.main(["--data", str(data_file), "--floor", str(floor)])
    out = capsys.readouterr().out
    assert "| no model: start predictor chosen by inner folds | - | - |" in out
    # the ESL's folds 0..6 score 1..7; the inner prior's per-fold means are far above: lower on all 7
    assert "on the ESL's 7 folds: ESL lower on 7 of 7." in out
    assert "no model" not in protocols_text(read_gathered([data_file]))  # without a floor: no such row
    assert table_multi.main(["--floor", str(floor)]) == 2
    assert "needs --data" in capsys.readouterr().err


def test_gather_keeps_each_fold_and_skips_the_fold_mean(tmp_path):
    metrics = {"model": "esl", "shapes": PAPER, "seed": 0, "protocol": "heldout", "frechet_mean": 2.0,
               "warm_start_scored_frechet": 3.0, "per_shape": {"CShape": 2.0}, "device": "cpu"}
    for k in range(2):
        (tmp_path / "r" / "folds" / str(k)).mkdir(parents=True)
        (tmp_path / "r" / "folds" / str(k) / "metrics.json").write_text(json.dumps({**metrics, "fold": k}))
    (tmp_path / "r" / "metrics.json").write_text(json.dumps({**metrics, "fold": None}))  # the mean: skipped
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "metrics.json").write_text(json.dumps({**metrics, "protocol": "train", "fold": None,
                                                             "shapes": ["CShape"]}))
    recs = gather_runs(tmp_path)
    assert [(r["dir"], r["fold"], r["set"]) for r in recs] == [("r/folds/0", 0, "paper"), ("r/folds/1", 1, "paper"),
                                                              ("t", None, "CShape")]
    table_multi.main(["--gather", str(tmp_path), "--json", str(tmp_path / "g.json")])
    assert read_gathered([tmp_path / "g.json"]) == recs
    with pytest.raises(InvalidConfigError, match="not a folder"):
        gather_runs(tmp_path / "nowhere")
