"""Runs many ``python -m MODULE ARGV...`` command lines, each in its own process, for a fraction of the cost.

Most of a command line's start-up is importing the same third-party libraries (JAX, Flax, SciPy,
MuJoCo: seconds each time). This server imports them once, then forks one child per command: the
child runs the module as ``python -m`` does (``runpy``, ``__name__ == "__main__"``), with its own
stdout and stderr (file descriptors, so C-level output counts too), and exits with the command's exit
status, after the interpreter's own exit steps (non-daemon threads joined, ``atexit`` handlers). Every
project module is imported by the child itself, so what a command prints or does on import still shows;
what the preloaded libraries print on import goes to this server's own stderr (the caller checks it).

Forking is safe because nothing here has started JAX's backends (checked before the first fork); a
child that starts them gets its own.

    python tests/cli_forkserver.py CASES.json RESULTS.json JOBS

``CASES.json``: ``[[id, module, [argv...]], ...]``; ``RESULTS.json``: ``{id: [returncode, stdout, stderr]}``
(returncode ``-9`` for a command killed at its 300 s limit).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time

PRELOAD = ("numpy", "scipy.linalg", "jax", "jax.numpy", "flax.nnx", "optax", "orbax.checkpoint", "mujoco")
TIMEOUT_S = 300


def _child(module: str, argv: list[str], out_fd: int, err_fd: int) -> None:
    """Becomes ``python -m module *argv`` with stdout/stderr on the given descriptors; never returns."""
    import atexit
    import runpy
    import threading
    import traceback

    os.dup2(out_fd, 1)
    os.dup2(err_fd, 2)
    sys.argv = [module, *argv]
    code = 0
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except SystemExit as e:
        if isinstance(e.code, int) or e.code is None:
            code = e.code or 0
        else:  # sys.exit("message"): the message on stderr, status 1
            print(e.code, file=sys.stderr)
            code = 1
    except BaseException:  # noqa: BLE001  (as the interpreter does: traceback, status 1)
        traceback.print_exc()
        code = 1
    try:
        threading._shutdown()  # the interpreter's exit: join non-daemon threads, then atexit
        atexit._run_exitfuncs()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def run_all(cases: list[list], jobs: int) -> dict[str, list]:
    """``{id: [returncode, stdout, stderr]}`` of every case, at most ``jobs`` children at a time."""
    import jax._src.xla_bridge as xb

    if xb._backends:  # a started backend's threads do not survive a fork
        raise RuntimeError("JAX backends were started before forking")
    results, running, todo = {}, {}, list(cases)
    tmp = tempfile.mkdtemp()  # not TemporaryDirectory: its exit hook would run in every child
    try:
        while todo or running:
            while todo and len(running) < jobs:
                cid, module, argv = todo.pop(0)
                paths = (os.path.join(tmp, f"{cid}.out"), os.path.join(tmp, f"{cid}.err"))
                fds = [os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC) for p in paths]
                sys.stdout.flush()
                sys.stderr.flush()
                pid = os.fork()
                if pid == 0:
                    _child(module, argv, *fds)
                for fd in fds:
                    os.close(fd)
                running[pid] = (cid, paths, time.monotonic())
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                for p, (cid, _, t0) in list(running.items()):
                    if time.monotonic() - t0 > TIMEOUT_S:
                        os.kill(p, 9)
                time.sleep(0.02)
                continue
            cid, paths, _ = running.pop(pid)
            out, err = (open(p, errors="replace").read() for p in paths)
            results[cid] = [os.waitstatus_to_exitcode(status), out, err]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return results


def main() -> None:
    cases_path, results_path, jobs = sys.argv[1], sys.argv[2], int(sys.argv[3])
    sys.path[0] = os.getcwd()  # as ``python -m`` has it: the working directory, not tests/
    for name in PRELOAD:
        __import__(name)
    with open(cases_path) as f:
        cases = json.load(f)
    results = run_all(cases, jobs)
    with open(results_path, "w") as f:
        json.dump(results, f)


if __name__ == "__main__":
    main()
