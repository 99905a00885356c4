"""The commands that print docs' tables from committed JSON: eval.sim_tables (docs/results/sim.md) and
bench.run --args / --read (docs/benchmarks.md), on tiny hand-written files."""

import json
import os
import subprocess

import pytest

import bench.run as bench_run
import bench.runner
from bench.records import markdown_tables
from eval import sim_tables


def _level(frechet, on_board, seed_means):
    on = [x for x, o in zip(frechet, on_board) if o]
    return dict(frechet=frechet, on_board=on_board, frechet_mean=sum(frechet) / len(frechet),
                frechet_seed_means=seed_means, frechet_on_board_mean=sum(on) / len(on), arms=len(frechet), diverged_arms=0,
                unreachable_arms=on_board.count(False))


def _file(path, levels):
    """Models A (base) and B (other), seeds 0 and 1, two arms per seed; ``levels``: sigma -> (A arms, B arms)."""
    res = {}
    for label, i in (("A", 0), ("B", 1)):
        entry = {"runs": ["r0", "r1"], "seeds": [0, 1]}
        for sigma, arms in levels.items():
            fr, on = arms[i]
            entry[sigma] = _level(fr, on, [sum(fr[:2]) / 2, sum(fr[2:]) / 2])
        res[label] = entry
    path.write_text(json.dumps({"shape": "Sshape", "noise": [0.0], "repeats": 2, "points": 10, "results": res}))
    return str(path)


@pytest.fixture
def two_files(tmp_path):
    t, f = True, False
    f1 = _file(tmp_path / "a.json", {"0": (([1.0, 1.0, 2.0, 2.0], [t, t, t, t]), ([2.0, 2.0, 3.0, 3.0], [t, t, t, t])),
                                     "0.01": (([10.0, 20.0, 30.0, 100.0], [t, t, t, f]),
                                              ([8.0, 18.0, 34.0, 90.0], [t, t, t, f]))})
    f2 = _file(tmp_path / "b.json", {"0.01": (([12.0, 100.0, 30.0, 30.0], [t, f, t, t]),
                                              ([10.0, 20.0, 28.0, 32.0], [t, t, t, t]))})
    return f1, f2


def test_pooled_table_pools_files_by_model(two_files, capsys):
    assert sim_tables.main(list(two_files)) == 0
    rows = {(r[0], r[1]): r for r in markdown_tables(capsys.readouterr().out)[0]["rows"]}
    # A at 0.01 over both files: 8 arms, mean 332 / 8, 2 off board, on-board mean over the other 6 = 132 / 6.
    assert rows["A", "0.01"][2:] == ["2", "8", "41.50", "2", "0", "22.00", "0: 35.50, 1: 47.50"]
    assert rows["A", "0"][2:] == ["1", "4", "1.50", "0", "0", "1.50", "0: 1.00, 1: 2.00"]
    assert rows["B", "0.01"][4] == "30.00" and rows["B", "0.01"][5] == "1"


def test_paired_table_pools_seeds_over_the_files_that_have_the_level(two_files, capsys):
    assert sim_tables.main([*two_files, "--base", "A", "--other", "B", "--resamples", "200"]) == 0
    t = markdown_tables(capsys.readouterr().out)[0]
    rows = {r[0]: r for r in t["rows"]}
    assert rows["0"][1:7] == ["1", "4", "1.50", "2.50", "+1.00", "[+1.00, +1.00]"]  # only file 1 has sigma 0
    assert rows["0"][7] == "0 of 2"
    r = rows["0.01"]
    assert r[1:6] == ["2", "8", "41.50", "30.00", "-11.50"]
    # seed 0: A (10, 20, 12, 100) -> 35.5, B (8, 18, 10, 20) -> 14; seed 1: A 47.5 -> B 46.
    assert r[7] == "2 of 2" and r[8] == "0: 35.50 → 14.00, 1: 47.50 → 46.00"
    # off board: A 2 of 8, B 1; on board under both: 6 arms, A (10, 20, 30, 12, 30, 30) / B (8, 18, 34, 10, 28, 32).
    assert r[9] == "2 / 1" and r[10] == "6: 22.00 / 21.67"
    assert sim_tables.main([two_files[0], "--base", "A"]) == 2  # --other missing
    assert sim_tables.main([two_files[0], "--base", "A", "--other", "C"]) == 2


def test_bench_run_args_are_recorded_and_read_back(tmp_path, monkeypatch, capsys):
    table = "| topology | batch | ms |\n|---|---|---|\n| bernoulli | 1 | 3.50 |\n"

    def fake_benchmark(cmd, timeout):
        assert cmd[1:] == ["-m", "bench.matvec", "--batch", "1", "--repeats", "3"] and timeout == 900.0
        return 0, "compiling\n" + table

    monkeypatch.setattr(subprocess, "run", lambda cmd, **kw: subprocess.CompletedProcess(cmd, 1, "", ""))
    monkeypatch.setattr(bench.runner, "run_group", fake_benchmark)  # no benchmark runs: its output is given
    loads = iter([(4.25, 3.0, 2.0)])  # before the benchmark; every later call: after it
    monkeypatch.setattr(os, "getloadavg", lambda: next(loads, (1.5, 3.0, 2.0)))
    out = tmp_path / "b.json"
    assert bench_run.main(["--only", "matvec", "--args=--batch 1 --repeats 3", "--out", str(tmp_path / "o"),
                           "--json", str(out)]) == 0
    rec = json.loads(out.read_text())["benchmarks"][0]
    assert rec["command"] == "bench.matvec --batch 1 --repeats 3" and (rec["load"], rec["load_after"]) == (4.25, 1.5)
    assert rec["tables"] == markdown_tables(table)
    capsys.readouterr()
    assert bench_run.main(["--read", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "== matvec (ok, 0 s, load 4.25 -> 1.5): bench.matvec --batch 1 --repeats 3" in printed
    assert "| bernoulli | 1 | 3.50 |" in printed
    assert bench_run.main(["--only", "matvec,latency", "--args=--quick"]) == 2  # --args: one benchmark only
    assert bench_run.main(["--args=--quick"]) == 2
