"""bench/gpu.sh and scripts/gpu_train.sh: every section they name exists, is described and runs a real module;
an unknown section is refused before any setup."""

import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _run(script, *args):
    return subprocess.run(["bash", str(ROOT / script), *args], capture_output=True, text=True, timeout=60, cwd=ROOT)


def test_gpu_sh_sections_are_described_and_run_existing_benchmarks():
    text = (ROOT / "bench/gpu.sh").read_text()
    known = re.search(r'^KNOWN=" (.*) "$', text, re.M).group(1).split()
    described = re.findall(r"^#   (\w+) ", text, re.M)
    run = re.findall(r"^section (\w+) \d+ ", text, re.M)
    assert known == described == run and "control_step" in known
    modules = set(re.findall(r"python3 -m (bench\.\w+)", text))
    assert "bench.control_step" in modules
    for m in modules:
        assert (ROOT / (m.replace(".", "/") + ".py")).is_file(), m
    usage = _run("bench/gpu.sh")
    assert usage.returncode == 2 and all(f"  {s} " in usage.stdout for s in known)


@pytest.mark.parametrize("script,known", [("bench/gpu.sh", "latency"), ("scripts/gpu_train.sh", "sweep")])
def test_unknown_section_is_refused_before_setup(script, known):
    r = _run(script, known, "bogus")
    assert r.returncode == 2 and "unknown section bogus" in r.stdout and known in r.stdout.split("known")[-1]

