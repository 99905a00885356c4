"""A sweep killed with SIGTERM stops its worker processes (they would go on writing the run directories)."""

import os
import pathlib
import signal
import subprocess
import sys
import time


def _workers(pid: int) -> list[int]:
    """Child processes of ``pid`` that are multiprocessing spawn workers."""
    out = []
    for task in pathlib.Path(f"/proc/{pid}/task").glob("*"):
        for child in (task / "children").read_text().split():
            try:
                if b"spawn_main" in pathlib.Path(f"/proc/{child}/cmdline").read_bytes():
                    out.append(int(child))
            except FileNotFoundError:
                pass
    return out


def _alive(pid: int) -> bool:
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_sigterm_of_a_sweep_stops_its_workers(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "train.sweep", "--variants", "esl_vp", "--shapes", "S",
                             "--protocol", "heldout", "--folds", "0,1", "--jobs", "2", "--workdir", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        deadline = time.time() + 60
        while len(workers := _workers(proc.pid)) < 2 and time.time() < deadline:
            time.sleep(0.5)
        assert len(workers) == 2, proc.stderr.read1().decode() if proc.poll() is not None else "no workers"
        time.sleep(3)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err.decode()
        time.sleep(1)
        assert not [w for w in workers if _alive(w)]
    finally:
        if proc.poll() is None:
            proc.kill()
