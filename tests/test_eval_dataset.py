"""The dataset summary command: outputs, numbers against the loader, user errors."""

import json
import subprocess
import sys

import numpy as np

from esl_mjx.data import lasa
from eval import dataset


def test_summary_files_and_numbers(tmp_path, capsys):
    assert dataset.main(["--out", str(tmp_path / "o")]) == 0
    summary = json.loads((tmp_path / "o" / "lasa_summary.json").read_text())
    assert list(summary) == list(lasa.SHAPES)
    s = lasa.load("S")
    assert summary["Sshape"]["demos"] == 7 and summary["Sshape"]["points"] == 1000
    np.testing.assert_allclose(summary["Sshape"]["bbox"]["xmin"], s.pos[..., 0].min())
    np.testing.assert_allclose(summary["Sshape"]["bbox"]["ymax"], s.pos[..., 1].max())
    png = (tmp_path / "o" / "lasa_shapes.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    assert "Sshape" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["lasa_shapes.png", "lasa_summary.json"]


def test_unwritable_out_is_one_line_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = subprocess.run([sys.executable, "-m", "eval.dataset", "--out", str(blocker / "sub")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().startswith("error: --out") and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
