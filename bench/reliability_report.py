"""The Markdown report of a ``bench.reliability`` record: what each fault did and what it lost
(``docs/reliability.md``, printed from ``docs/data/reliability.json``)."""

from __future__ import annotations

__all__ = ["render"]


def _dash(v) -> str:
    return "-" if v is None else str(v)


def render(record: dict) -> str:
    """The Markdown report of a :func:`measure` record (``docs/reliability.md`` from
    ``docs/data/reliability.json``)."""
    lines = ["# Reliability: faults injected and what was lost", "",
             f"Produced by `{record['command']}` ({record['date']}, {record['machine']}; the record: "
             "`docs/data/reliability.json`, printed by `python -m bench.reliability --from docs/data/reliability.json`). "
             "Each run is a tiny training (64 reservoir nodes) through the real code path; see the module docstring of "
             "`bench/reliability.py`. The tests (`tests/test_fault_injection.py`) run a subset of the same faults.", "",
             "## SIGKILL during training, then rerun of the same command", "",
             "| run | fault | killed | step reached | resumed from | steps lost | ckpt every | final metrics |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in record["kills"]:
        worst, same = r["worst_difference"], r["same_metrics"]
        verdict = "bitwise equal" if worst == 0 and same else f"equal to {worst:.1e}" if same else f"DIFFERENT ({worst:.1e})"
        lines.append(f"| {r['run']} | {r['fault']} | {'yes' if r['killed'] else 'no (had finished)'} | "
                     f"{_dash(r['reached'])} | {r['resume_from']} | {_dash(r['lost'])} | {r['ckpt_every']} | {verdict} |")
    kills = record["kills"]
    within = sum((r["lost"] or 0) <= r["ckpt_every"] for r in kills)
    lines += ["", f"{len(kills)} kills: {within} lost at most one checkpoint interval, "
              f"{sum(r['same_metrics'] for r in kills)} ended with the uninterrupted run's metrics. \"Steps lost\" is "
              "the last step the progress output showed minus the checkpoint resumed from (the progress output lags, "
              "so it is a lower bound within one interval).", "", "## Damaged newest checkpoint", "",
              "| run | damage | outcome |", "|---|---|---|"]  # fmt: skip
    for d in record["damage"]:
        if d["rc"] == 0 and d["warning"]:
            outcome = (f"reported (`{d['warning'][:90]}…`), resumed from the previous checkpoint; "
                       f"lost {d['lost']} steps")
        elif d["rc"] == 0:
            outcome = "not detected (restored without error)"
        else:
            outcome = f"**not handled**: exit {d['rc']}, traceback (`{d['last_stderr_line'][:90]}`)"
        lines.append(f"| {d['run']} | {d['damage']} the largest file of checkpoint {d['step']} | {outcome} |")
    lines += ["", "Every run kind restores through `CheckpointStore.restore_newest_valid` "
              "(`esl_mjx.run.checkpoint_store`): a damaged checkpoint is reported in one line, moved to "
              "`corrupt_checkpoints/`, and the previous one is used.", "",
              "## SIGKILL of an output writer (`eval.dataset`)", "",
              "| killed after (s) | exit | files under final names | partial files |", "|---|---|---|---|"]
    for w in record["writers"]:
        lines.append(f"| {w['delay']} | {w['rc']} | {', '.join(w['files']) or '-'} | {', '.join(w['partial']) or 'none'} |")
    lines += ["", "Every output goes through `esl_mjx.run.atomic_write.atomic_path` (temporary name, fsync, rename), so a "
              "killed writer leaves either the complete file or none; it can leave a hidden `.NAME.tmp.*` file, "
              "which no reader opens.", ""]
    return "\n".join(lines)
