"""bench.native_batched's table of a kept record: every ratio is the record's own two numbers divided,
recomputed here from the JSON (the figures docs/benchmarks.md quotes)."""

import json
import statistics

from bench.native_batched import show

RECORD = "docs/data/benchmarks/native_batched_kernel.json"


def test_show_prints_each_round_and_the_ratios_of_the_kept_record():
    r = json.load(open(RECORD))
    out = show(RECORD).splitlines()
    rows = [ln for ln in out if ln.startswith("| 1 |") or ln.startswith("| 2 |") or ln.startswith("| 3 |")]
    assert len(rows) == 2 * len(r["rounds"]) == 6
    old16 = [rd["old"]["matvec_ms"]["16"] for rd in r["rounds"]]
    new16 = [rd["new"]["matvec_ms"]["16"] for rd in r["rounds"]]
    line = next(ln for ln in out if ln.startswith("| matvec b16 |"))
    cells = [c.strip() for c in line.strip("|").split("|")][1:]
    assert [float(c) for c in cells[:-1]] == [round(n / o, 2) for n, o in zip(new16, old16)]
    assert float(cells[-1]) == round(statistics.median(n / o for n, o in zip(new16, old16)), 2)
    assert float(cells[-1]) < 0.5  # the record's finding: the batched product well under half its old time
    fit = next(ln for ln in out if ln.startswith("| `esl` fit |"))
    med = statistics.median(rd["new"]["fit"]["wall_s"] / rd["old"]["fit"]["wall_s"] for rd in r["rounds"])
    assert fit.endswith(f"| {med:.2f} |")
