"""bench.run's data behind the benchmark tables: Markdown tables parsed to JSON and printed back."""

import json

from bench.run import markdown_tables, main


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
