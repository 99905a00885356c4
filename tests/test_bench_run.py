"""bench.run's data behind the benchmark tables: Markdown tables parsed to JSON and printed back."""

import json

from bench.records import markdown_tables
from bench.run import main


TEXT = """compiling...
| kernel | batch | ms |
|---|---|---|
| gather | 1 | 0.40 |
| pallas | 1 | 0.58 |
note
| a | b |
|:--|--:|
| x | y |
| not | a table |
"""


def test_markdown_tables_by_hand():
    t = markdown_tables(TEXT)
    assert t == [{"header": ["kernel", "batch", "ms"], "rows": [["gather", "1", "0.40"], ["pallas", "1", "0.58"]]},
                 {"header": ["a", "b"], "rows": [["x", "y"], ["not", "a table"]]}]
    assert markdown_tables("| only | a row |\nplain") == []  # no separator line: not a table


def test_read_prints_the_tables_it_was_given(tmp_path, capsys):
    rec = {"machine": "cpu (2 cores)", "date": "2026-12-16", "gpu": False,
           "benchmarks": [{"name": "matvec", "status": "ok", "seconds": 3, "command": "--quick",
                           "tables": markdown_tables(TEXT)}]}
    f = tmp_path / "b.json"
    f.write_text(json.dumps(rec))
    assert main(["--read", str(f)]) == 0
    out = capsys.readouterr().out
    assert "== matvec (ok, 3 s): --quick" in out and "| pallas | 1 | 0.58 |" in out
    assert markdown_tables(out)[0] == markdown_tables(TEXT)[0]  # the printed table parses back the same



def test_a_timeout_kills_the_benchmarks_children_too(tmp_path):
    """A benchmark whose child outlives it (a worker pool) is stopped at the limit with its output so
    far, and the child is gone too (``subprocess.run``'s timeout kills the direct child only: the
    grandchild ran on, holding a core, for the rest of the benchmarks)."""
    import os
    import sys
    import time

    from bench.runner import run_group

    pid_file = tmp_path / "pid"
    child = f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(60)"
    code = (f"import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', {child!r}]); "
            "print('started', flush=True); time.sleep(60)")
    t0 = time.perf_counter()
    rc, text = run_group([sys.executable, "-c", code], timeout=3.0)
    assert rc is None and "started" in text and time.perf_counter() - t0 < 20
    pid = int(pid_file.read_text())
    for _ in range(50):  # killed: gone once its new parent reaps it
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        with open(f"/proc/{pid}/stat") as f:
            if f.read().split(")")[-1].split()[0] == "Z":  # a zombie is dead, awaiting its reaper
                break
        time.sleep(0.1)
    else:
        raise AssertionError(f"the benchmark's child {pid} outlived the timeout")
    assert run_group([sys.executable, "-c", "import sys; print('out'); sys.exit(3)"], 20.0) == (3, "out\n")
