"""The arm study's command lines (``-h`` on each for its flags):

    python -m studies.arm train --label {kinematic,ff,ff_ens,noise_control} ...    # the LASA-side runs
    python -m studies.arm evaluate --runs DIR... --out STUDY.json ...              # every label on the held-out demo
    python -m studies.arm merge STUDY.json... --out STUDY.json                     # studies evaluated apart, in one
    python -m studies.arm report STUDY.json --out docs/results/sim.md ...          # the report
    python -m studies.arm program --out DIR ...                                    # all of it, one process
    python -m studies.arm fit-time [--label kinematic] ...                         # one LASA run's time and compiles
    python -m studies.arm feedback --runs DIR... --out F.json                      # drawings fed a pen off their chunk
"""

from __future__ import annotations

import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from studies import dispatch

__all__ = ["COMMANDS", "main"]

COMMANDS = {"train": "studies.arm.train:main", "evaluate": "studies.arm.evaluate:evaluate_main",
            "merge": "studies.arm.evaluate:merge_main", "report": "studies.arm.evaluate:report_main",
            "program": "studies.arm.program:main", "fit-time": "studies.arm.fit_time:main",
            "feedback": "studies.arm.feedback:main"}


def main(argv: list[str] | None = None) -> int:
    return dispatch("python -m studies.arm", COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
