"""The 30-shape table's pairing and the default's rule (studies.recovery.table) against hand-computed values."""

import json

import numpy as np
import pytest

from studies.recovery import table as T
from esl_mjx.sim.paired import paired_difference


def _run(frechet, rho=(1.0, 1.0), pushed=(5.0, 5.0), final=0.0):
    by = {f"r5_q{q}": {"rho_tail_median": r, "rho_end_median": r, "pushed_frechet_median": p}
          for q, r, p in zip((5, 10), rho, pushed)}
    return {"frechet_mean": frechet, "push": {"after": [5, 10], "by": by},
            "convergence": {"final_distance_mean": final}}


def _runs(cand_frechet, ff_worst=10.0):
    runs = {}
    for i, s in enumerate(("A", "B", "C", "D")):
        runs[f"cand/{s}/fold{i}_seed0"] = _run(cand_frechet[i], rho=(0.1, 0.15), pushed=(2.0 + i, 2.5 + i), final=0.1)
        for k in range(7):  # the template on every fold; only fold i pairs with the candidate
            runs[f"inner_prior/{s}/fold{k}_seed0"] = _run(2.0 + i if k == i else 100.0, pushed=(5.0 + i, 5.0 + i))
            runs[f"ff/{s}/fold{k}_seed0"] = {"frechet_mean": ff_worst if k == 6 else 1.0}
    return runs


def test_pairs_each_shape_on_the_candidates_fold_only():
    runs = _runs([1.5, 3.5, 3.0, 5.5])
    v = T.fold_values(runs, "frechet")
    folds = T.folds_of(v, "cand")
    assert folds == {"A": {0}, "B": {1}, "C": {2}, "D": {3}}
    assert T.on_folds(v, "inner_prior", folds) == {"A": 2.0, "B": 3.0, "C": 4.0, "D": 5.0}  # not the 100s
    d = T.paired(v, "cand", "inner_prior", folds)
    ref = paired_difference([2.0, 3.0, 4.0, 5.0], [1.5, 3.5, 3.0, 5.5])
    assert d == ref and d["diff"] == pytest.approx(-0.125)


def test_the_rule_met_and_each_condition_failing():
    by = {m: T.fold_values(_runs([1.5, 3.5, 3.0, 5.5]), m) for _, m, _ in T.COLUMNS}
    verdict = T.rule(by, "cand")
    assert [ok for _, ok, _ in verdict] == [True] * 6, verdict
    assert verdict[0][2].startswith("-3.00 [-3.00, -3.00] over 4 shapes, below on 4")
    assert (verdict[3][2], verdict[4][2], verdict[5][2]) == ("0.10 over 4 folds", "0.15 over 4 folds", "0 of 4 folds")


@pytest.mark.parametrize("case, failing", [("above", 2), ("ff", 5), ("rho", 4)])
def test_each_condition_fails_alone(case, failing):
    runs = _runs([4.0, 5.0, 6.0, 7.0] if case == "above" else [1.5, 3.5, 3.0, 5.5], ff_worst=2.0 if case == "ff" else 10.0)
    if case == "rho":
        for s, k in (("A", 0), ("B", 1), ("C", 2)):
            runs[f"cand/{s}/fold{k}_seed0"]["push"]["by"]["r5_q10"]["rho_tail_median"] = 0.9
    by = {m: T.fold_values(runs, m) for _, m, _ in T.COLUMNS}
    verdict = T.rule(by, "cand")
    assert [i for i, (_, ok, _) in enumerate(verdict) if not ok] == [failing], verdict
    if case == "ff":  # 2 × FF's worst fold (2.0) = 4: B (3.5) is under it, D (5.5) is over it
        assert verdict[5][2] == "1 of 4 folds; D fold 3: 5.50 > 4.00"
    assert "the rule for cand (all shapes): not met" in T.table_text(runs, ["cand"], ["cand", "inner_prior", "ff"])


def test_cli_table_reads_only_ff_from_records(tmp_path, capsys):
    from studies.recovery.__main__ import main

    runs = _runs([1.5, 3.5, 3.0, 5.5])
    sweep = {k: v for k, v in runs.items() if not k.startswith("ff/")}
    rec = {k: v for k, v in runs.items() if k.startswith("ff/")} | {"cand/A/fold0_seed0": _run(99.0)}
    (tmp_path / "s.json").write_text(json.dumps(sweep))
    (tmp_path / "r.json").write_text(json.dumps(rec))
    assert main(["table", str(tmp_path / "s.json"), "--recorded", str(tmp_path / "r.json"), "--candidates", "cand",
                 "--models", "cand,inner_prior,ff"]) == 0
    out = capsys.readouterr().out
    assert "| cand | 4 | 3.38 | 0.10 | 0.15 | 3.50 | 4.00 | 0.10 |" in out and "the rule for cand (all shapes): met" in out
    assert "| ff | 4 | 1.00 | – | – | – | – | – |" in out


def test_cli_table_refuses_a_model_with_no_runs(tmp_path, capsys):
    from studies.recovery.__main__ import main

    (tmp_path / "s.json").write_text(json.dumps(_runs([1.5, 3.5, 3.0, 5.5])))
    assert main(["table", str(tmp_path / "s.json"), "--candidates", "cand", "--reference", "bogus"]) == 2
    err = capsys.readouterr().err
    assert "'bogus' has no held-out runs" in err and err.count("\n") == 1
    runs = {k: v for k, v in _runs([1.5, 3.5, 3.0, 5.5]).items() if not k.startswith("inner_prior/")}
    runs["inner_prior/A/fold6_seed0"] = _run(2.0)  # on a fold the candidate did not run
    (tmp_path / "t.json").write_text(json.dumps(runs))
    assert main(["table", str(tmp_path / "t.json"), "--candidates", "cand", "--models", "cand,inner_prior"]) == 2
    assert "'inner_prior' has none of the folds 'cand' ran" in capsys.readouterr().err
