"""bench.compile_ahead's table from a kept record: each mark read from a program's timing lines, the medians'
ratio per column computed by hand (the record's times are the program's own ``at_s``)."""

import doctest

import bench.compile_ahead as ca


def _run(variant, e2e, step0, ff, report):
    ahead = 5.0 if variant == "ahead" else None
    return dict(variant=variant, loadavg_before=0.5, loadavg_after=1.0,
                marks={"e2e compiled ahead": ahead, "e2e started": e2e, "e2e step 0 done": step0,
                       "ff compiled ahead": ahead, "ff e2e done": ff, "report": report})


def test_the_ratio_row_is_each_columns_median_ahead_over_where_it_starts():
    record = dict(runs=[_run("ahead", 10.0, 12.0, 30.0, 31.0), _run("where it starts", 10.0, 20.0, 45.0, 46.0),
                        _run("ahead", 12.0, 14.0, 34.0, 35.0), _run("where it starts", 10.0, 24.0, 47.0, 50.0)])
    table = ca._table(record).splitlines()
    assert table[2] == "| ahead | 0 | 5.0 | 10.0 | 12.0 | 5.0 | 30.0 | 31.0 | 0.50 → 1.00 |"
    assert table[3] == "| where it starts | 0 | – | 10.0 | 20.0 | – | 45.0 | 46.0 | 0.50 → 1.00 |"
    # 11/10, 13/22, 32/46, 33/48; nothing for the marks only the ahead runs have
    assert table[-1] == "| ratio ahead ÷ where it starts | median |  | 1.10 | 0.59 |  | 0.70 | 0.69 | |"


def test_marks_take_the_first_matching_line_and_the_doc_example_holds():
    lines = [{"at_s": 3.0, "what": "end to end step 0: loss 0.1 (1.0 s)"}, {"at_s": 4.0, "what": "end to end step 0: again"}]
    assert ca.marks(lines)["e2e step 0 done"] == 3.0
    assert doctest.testmod(ca).failed == 0
