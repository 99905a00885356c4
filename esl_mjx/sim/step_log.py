"""What an end-to-end run reports per step: a progress bar (or one line per step), TensorBoard scalars.

Scalars under ``tb/`` (:class:`~esl_mjx.run.tensorboard.ScalarLog`, the tags of every pipeline):
``train/<metric>`` (loss, lr, valid / diverged / unreachable arms, grad_norm, clipped,
arm_steps_per_s) at step ``i + 1`` (after the update of step ``i``), and ``select/loss`` at step
``i`` (the candidate before it). With ``progress=False`` (batch jobs) every step prints one line.
"""

from __future__ import annotations

import os

__all__ = ["StepLog"]


class StepLog:
    """The bar over steps ``start .. total - 1`` (iterate :attr:`steps`) and the TensorBoard writer."""

    def __init__(self, workdir: str | os.PathLike, desc: str, start: int, total: int, progress: bool):
        from tqdm import tqdm

        from esl_mjx.run.tensorboard import ScalarLog

        self.progress = progress
        self.tb = ScalarLog(workdir)
        self.steps = tqdm(range(start, total), initial=start, total=total, disable=not progress, desc=desc,
                          dynamic_ncols=True)

    def candidate(self, step: int, vm: dict[str, float]) -> None:
        """A candidate's score on the fixed validation batch."""
        self.tb.write(step, {"loss": vm["loss"]}, prefix="select")
        if not self.progress:
            print(f"select at step {step}: validation loss {vm['loss']:.4e}, {int(vm['diverged_arms'])} diverged, "
                  f"{int(vm['unreachable_arms'])} off board", flush=True)

    def step(self, step: int, m: dict[str, float], seconds: float, arm_steps: int, diverged_total: int) -> None:
        """Step ``step``'s metrics ``m`` (``clipped`` included), its wall time and the run's diverged arms."""
        rate = arm_steps / seconds
        if not self.progress:
            print(f"step {step + 1}: loss {m['loss']:.4e}, {seconds:.2f} s, {int(m['diverged_arms'])} diverged arms, "
                  f"{int(m['unreachable_arms'])} off board (trained on)", flush=True)
        self.steps.set_postfix(loss=f"{m['loss']:.3e}", arm_steps_s=f"{rate:.3g}", diverged=diverged_total)
        self.tb.write(step + 1, {**m, "arm_steps_per_s": rate})

    def close(self) -> None:
        self.tb.close()
