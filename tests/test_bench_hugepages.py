"""bench.hugepages: each side's child really runs with the tunable on or off, its page faults are
counted (a closed form: a touched buffer of B bytes in 4 KB pages faults at least B / 4096 times), and
the stage times and tables come from a run's own log and record."""

import doctest
import json
import os
import pathlib
import platform
import statistics

import pytest

import bench.hugepages as hp

ROWS = "docs/data/benchmarks/multitask_default_cpu_rows.json"
TOUCH = 200 << 20  # bytes the child writes
CHILD = ["-c", f"import os; b = bytearray({TOUCH}); print(os.environ.get('GLIBC_TUNABLES'))"]


def test_doctests():
    assert doctest.testmod(hp).failed == 0


def _thp_usable() -> bool:
    try:
        mode = pathlib.Path("/sys/kernel/mm/transparent_hugepage/enabled").read_text()
    except OSError:
        return False
    lib, ver = platform.libc_ver()
    return lib == "glibc" and tuple(map(int, ver.split(".")[:2])) >= (2, 35) and "[never]" not in mode


def test_each_side_sees_its_setting_and_the_off_side_faults_every_page(monkeypatch):
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.hugetlb=1")  # as scripts/env.sh leaves it
    off, on = hp.run_child(CHILD, False), hp.run_child(CHILD, True)
    assert off["returncode"] == on["returncode"] == 0
    assert off["log"][-1][1] == "None" and on["log"][-1][1] == "glibc.malloc.hugetlb=1"
    assert off["minor_faults"] >= TOUCH // 4096
    assert off["max_rss_mb"] >= TOUCH >> 20 and on["max_rss_mb"] >= TOUCH >> 20
    if _thp_usable():  # 2 MB pages: the buffer faults in ~100 times instead of ~51,000
        assert on["minor_faults"] < off["minor_faults"] / 10


def test_stages_of_a_kept_run_equal_its_recorded_stage_times():
    r = json.load(open(ROWS))  # assembled from the same log by hand when it was kept
    s = hp.stages(r["log"], r["wall_s"])
    assert {k: s[k] for k in r["stages_s"]} == pytest.approx(r["stages_s"], abs=0.051)
    assert s["inner_folds_sum"] == 18 + 12 * 10 + 11 * 3  # the "(N s)" of its 14 inner-fold lines
    with pytest.raises(ValueError, match="recipe selection"):
        hp.stages([row for row in r["log"] if "recipe" not in row[1]], r["wall_s"])


STEP = "docs/data/benchmarks/hugepages_step.json"
DEFAULT = "docs/data/benchmarks/multitask_default_hugepages.json"
RERUN = "docs/data/benchmarks/multitask_default_hugepages_rerun.json"


def test_show_of_the_kept_step_record_divides_each_rounds_own_numbers():
    r = json.load(open(STEP))
    out = hp.show(STEP).splitlines()
    rows = [ln for ln in out if ln[:4] in ("| 0 ", "| 1 ", "| 2 ")]
    assert len(rows) == len(r["rounds"]) == 3
    ratios = [rd["on"]["multitask_step_s"] / rd["off"]["multitask_step_s"] for rd in r["rounds"]]
    assert [float(ln.split("|")[5]) for ln in rows] == [round(x, 2) for x in ratios]
    assert out[-1] == f"median on ÷ off, multi-task step: {statistics.median(ratios):.2f}"
    for rd in r["rounds"]:  # the record's finding: a fifth of the page faults, in every round
        assert rd["on"]["minor_faults"] < rd["off"]["minor_faults"] / 4


def test_show_of_the_kept_default_record_and_its_runs_same_choices():
    r = json.load(open(DEFAULT))
    off, on = r["runs"]
    assert (off["hugepages"], on["hugepages"]) == (False, True)
    assert off["chosen"] == on["chosen"] and off["frechet_mean"] == on["frechet_mean"]  # same arithmetic
    for run in r["runs"]:  # the stage times are the run's own log's
        assert hp.stages(run["log"], run["wall_s"]) == run["stages_s"]
    last = hp.show(DEFAULT).splitlines()[-1]
    assert last == (f"on ÷ off: wall {on['wall_s'] / off['wall_s']:.2f}, recipe selection "
                    f"{on['stages_s']['recipe_selection'] / off['stages_s']['recipe_selection']:.2f}")


def test_the_rerun_chose_and_drew_the_same_and_kept_its_probes():
    (run,) = json.load(open(RERUN))["runs"]
    off, _ = json.load(open(DEFAULT))["runs"]
    assert run["hugepages"] and run["chosen"] == off["chosen"] and run["frechet_mean"] == off["frechet_mean"]
    assert hp.stages(run["log"], run["wall_s"]) == run["stages_s"]
    assert all(20 < g < 500 for g in run["dgemm_gflops_before_after"])  # GFLOP/s of a 2-core float64 product


@pytest.mark.parametrize("record", [STEP, DEFAULT, RERUN])
def test_benchmarks_md_quotes_the_tables_show_prints(record):
    doc = pathlib.Path("docs/benchmarks.md").read_text()
    for line in hp.show(record).splitlines()[1:]:
        assert line in doc, line
