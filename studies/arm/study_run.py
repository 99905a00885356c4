"""The steps of ``python -m studies.arm program`` (its docstring says what each does), in order, resumable."""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil
import time

from studies.arm.config import study_config, with_common_width

__all__ = ["LASA_ORDER", "run_study"]

LASA_ORDER = ("kinematic", "ff", "ff_ens")
STUDY, REPORT, TIMING = "study.json", "results_sim.md", "timing.jsonl"


def _note(out: pathlib.Path, t_start: float, what: str, **extra) -> None:
    """One line of progress, printed and appended to ``timing.jsonl``: seconds since the start, and the
    process's compilation so far (:mod:`esl_mjx.run.compile_log`: programs built, their seconds, cache hits)."""
    from esl_mjx.run import compile_log

    built = {k: round(v, 1) if isinstance(v, float) else v for k, v in compile_log.totals().items()}
    rec = dict(at_s=round(time.time() - t_start, 1), what=what, **extra, **built)
    print(json.dumps(rec), flush=True)
    with open(out / TIMING, "a") as f:
        f.write(json.dumps(rec) + "\n")


def _lasa_runs(a, seeds, runs: pathlib.Path, note, labels=LASA_ORDER, first=None) -> dict[tuple[str, int], pathlib.Path]:
    """Every seed's LASA run of ``labels``; ``first(label, run)`` is called once the first seed's is done."""
    from esl_mjx.data.lasa import resolve_name
    from esl_mjx.learn.pipeline import train_and_evaluate

    def config(label, s):
        cfg = study_config(label, resolve_name(a.shape), s, a.fold, a.lasa_steps, a.kinematic)
        return dataclasses.replace(cfg, reservoir=dataclasses.replace(cfg.reservoir,
                                                                      n_nodes=a.nodes or cfg.reservoir.n_nodes))

    # every seed's reservoir padded to the widest of them: one set of programs for all seeds, not one each
    cfgs = {label: dict(zip(seeds, with_common_width([config(label, s) for s in seeds]))) for label in labels}
    dirs = {}
    for s in seeds:
        for label in labels:
            wd = runs / f"{label}_{s}"
            m = train_and_evaluate(cfgs[label][s], wd, progress=False)
            note(f"{label} seed {s} trained", lasa_frechet=m["frechet_mean"], steps=m["steps"])
            dirs[label, s] = wd
            if first is not None and s == seeds[0]:
                first(label, wd)
    return dirs


def _e2e_configs(a, inits: dict[int, pathlib.Path], model: str = "esl", steps: int | None = None):
    """The fine-tune config of every seed of ``inits`` (seed -> the run it starts from), in its order."""
    from esl_mjx.data.lasa import resolve_name
    from train.configs.sim import default_config

    modules = tuple(m for m in a.e2e_train.split(",") if m)
    return [default_config(model, resolve_name(a.shape), s, mode="end_to_end", init_run=str(init),
                           batch=a.e2e_arms, points=a.e2e_points, segments=True, noise=a.e2e_noise, lr_peak=a.e2e_lr,
                           train_modules=modules, lr_scale=tuple(m for m in a.e2e_lr_scale.split(",") if m),
                           steps=steps or a.e2e_steps, warmup_steps=min(4, steps or a.e2e_steps),
                           select_batch=a.select_arms, select_every=a.select_every, checkpoint_every=10,
                           ik_iterations=a.e2e_ik_iterations, timestep=a.e2e_timestep,
                           eval_noise=(), model_xml=a.model_xml) for s, init in inits.items()]


class _Ahead:
    """A fine-tune's step compiled in a thread beside the fits that come before it
    (:func:`studies.arm.e2e_seeds.precompile`): XLA's compile leaves the interpreter free for them, so the
    fine-tune finds its program built. ``get()`` waits for it; a failure is logged and the step compiles
    where it is first called instead."""

    def __init__(self, configs, writer, init_run, note, what: str):
        import threading

        from studies.arm.e2e_seeds import precompile

        self.result = None

        def work():
            try:
                self.result = precompile(configs, writer, init_run)
                note(f"{what}: step compiled ahead")
            except Exception as e:  # noqa: BLE001  (reported; the fine-tune compiles its own)
                note(f"{what}: compiling ahead failed ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})")

        self.thread = threading.Thread(target=work, name=f"precompile {what}", daemon=True)
        self.thread.start()

    def get(self):
        self.thread.join()
        return self.result


def _evaluated(out: pathlib.Path, sigmas, a) -> set:
    """The (label, seed) pairs that ``out``'s study.json already holds at these sigmas, repeats and points."""
    path = out / STUDY
    if not path.is_file():
        return set()
    s = json.loads(path.read_text())
    if (s["sigmas"], s["repeats"], s["points"]) != (list(sigmas), a.repeats, a.points):
        return set()
    return {(r["label"], r["seed"]) for r in s["runs"]}


def _evaluate(out: pathlib.Path, dirs, sigmas, a, programs) -> dict:
    """``dirs`` on the held-out demo, merged into ``study.json`` with what is there."""
    from studies.arm.scoring import evaluate_study
    from studies.arm.study_file import merge_studies, read_study, write_study

    study = evaluate_study([str(d) for d in dirs], sigmas, a.repeats, a.points, programs)
    path = out / STUDY
    if path.is_file():
        old = read_study(path)
        keep = {(r["label"], r["seed"]) for r in study["runs"]}
        old = dict(old, records=[r for r in old["records"] if (r["label"], r["seed"]) not in keep],
                   runs=[r for r in old["runs"] if (r["label"], r["seed"]) not in keep],
                   controls=[c for c in old["controls"] if ("noise_control", c["seed"]) not in keep])
        study = merge_studies([old, study]) if old["records"] else study
    write_study(path, study)
    return study


def _controls(a, seeds, runs: pathlib.Path, kin: dict, train_pos, sim_steps: list[int], e2e: list[str],
              programs, note) -> list[pathlib.Path]:
    """Every seed's ``noise_control`` run (:mod:`studies.arm.control`): the feedback noise that ``--e2e-noise``
    causes, measured on the arm with the kinematic ESL (every seed in one program), then the kinematic
    recipe trained with it for ``sim_steps`` more steps; ``e2e``: the fine-tune each is matched to."""
    from studies.arm.control import kinematic_config, measured_matches, train_control

    ncs = [runs / f"noise_control_{s}" for s in seeds]
    for nc in ncs:
        nc.mkdir(parents=True, exist_ok=True)
    kins = [kinematic_config(kin["kinematic", s]) for s in seeds]
    matches = measured_matches(ncs, [str(kin["kinematic", s]) for s in seeds], kins, a.e2e_noise, train_pos,
                               a.match_arms, a.match_points, programs=programs)
    for s, k, nc, match, n, e in zip(seeds, kins, ncs, matches, sim_steps, e2e):
        train_control(nc, k, match, n, e, progress=False)
        note(f"noise_control seed {s} trained", input_noise=match["input_noise"])
    return ncs


def run_study(a, seeds, sigmas, data, out: pathlib.Path, t_start: float) -> None:
    from esl_mjx.run import compile_log
    from esl_mjx.sim.config import SimConfig
    from esl_mjx.sim.pipeline import demo_split, resolve_run
    from esl_mjx.sim.programs import SimPrograms
    from esl_mjx.sim.writer import build_writer
    from studies.arm.control import end_to_end_steps, kinematic_config
    from studies.arm.e2e_seeds import PROGRAM, steps_done, train_seeds
    from studies.arm.report import format_report, read_curves, write_report

    def note(what, **extra):
        _note(out, t_start, what, **extra)

    compile_log.start()
    runs = pathlib.Path(a.runs) if a.runs else out / "runs"
    note("start", seeds=seeds, sigmas=sigmas)
    writer = build_writer(a.model_xml)
    programs = SimPrograms(writer)
    have = _evaluated(out, sigmas, a)  # a rerun keeps what an earlier call evaluated (its study.json in OUT)

    def evaluate_lasa(dirs: dict, what: str) -> None:  # the LASA-trained runs not evaluated yet, seed by seed
        todo = [dirs[k] for k in sorted(dirs, key=lambda k: (k[1], LASA_ORDER.index(k[0]))) if k not in have]
        if todo:
            _evaluate(out, todo, sigmas, a, programs)
        note(f"{what} evaluated on the arm", kept=len(dirs) - len(todo))

    # The fine-tunes train (and select) through their configs' writer; every evaluation keeps the reference.
    overrides = SimConfig(ik_iterations=a.e2e_ik_iterations, timestep=a.e2e_timestep).writer_overrides
    train_writer = writer if overrides == SimConfig().writer_overrides else build_writer(a.model_xml, **overrides)
    ahead = {}

    def compile_ahead(model: str, label: str, name: str, steps: int | None = None):  # beside the other fits
        def start(lab, run):  # from the first seed's run of ``label``
            if lab == label and a.compile_ahead and steps_done(runs, name) < (steps or a.e2e_steps):
                ahead[model] = _Ahead(_e2e_configs(a, {s: runs / f"{label}_{s}" for s in seeds}, model, steps),
                                      train_writer, run, note, f"{name} ({model})")
        return start

    # The comparison the study is for comes first (kinematic, end to end), so a call cut short holds it.
    kin = _lasa_runs(a, seeds, runs, note, ("kinematic",), first=compile_ahead("esl", "kinematic", "e2e"))
    until = None if a.until is None else t_start + a.until
    configs = _e2e_configs(a, {s: kin["kinematic", s] for s in seeds})
    train_pos, _ = demo_split(resolve_run(configs[0]), data)
    ncs = None
    if a.e2e_init == "noise_control":  # the control first, matched to the planned fine-tune; it starts there
        ncs = _controls(a, seeds, runs, kin, train_pos, [a.e2e_steps] * len(seeds),
                        [str(runs / f"e2e_{s}") for s in seeds], programs, note)
        configs = _e2e_configs(a, dict(zip(seeds, ncs)))
    note(f"end to end starts from {a.e2e_init}")
    e2e = train_seeds(configs, runs, train_writer, until, log=lambda s: note(s),
                      precompiled=ahead["esl"].get() if "esl" in ahead else None)
    shutil.copyfile(runs / f"e2e_{PROGRAM}" / "curves.json", out / "e2e_curves.json")
    e2e_steps = json.loads((e2e[0] / "metrics.json").read_text())["steps"]
    note("end to end trained", steps=e2e_steps)
    evaluate_lasa(kin, "kinematic")
    _evaluate(out, e2e, sigmas, a, programs)  # always: a resumed fine-tune may have kept other parameters
    note("end_to_end evaluated on the arm")
    ff = _lasa_runs(a, seeds, runs, note, ("ff", "ff_ens"),
                    first=compile_ahead("ff", "ff", "ff_e2e", e2e_steps) if a.ff_e2e else None)
    evaluate_lasa(ff, "ff, ff_ens")
    kin.update(ff)
    if ncs is None:  # matched to the steps the fine-tune took
        steps = [end_to_end_steps(e, kinematic_config(kin["kinematic", s]))[0] for s, e in zip(seeds, e2e)]
        ncs = _controls(a, seeds, runs, kin, train_pos, steps, [str(e) for e in e2e], programs, note)
    _evaluate(out, ncs, sigmas, a, programs)
    note("noise_control evaluated on the arm")
    if a.ff_e2e:  # FF through the same program, as many steps as the ESL's (no deadline: its own budget)
        ffe = train_seeds(_e2e_configs(a, {s: kin["ff", s] for s in seeds}, "ff", e2e_steps), runs, train_writer, None,
                          log=lambda s: note(s), name="ff_e2e", precompiled=ahead["ff"].get() if "ff" in ahead else None)
        shutil.copyfile(runs / f"ff_e2e_{PROGRAM}" / "curves.json", out / "ff_e2e_curves.json")
        _evaluate(out, ffe, sigmas, a, programs)
        note("ff_end_to_end trained and evaluated on the arm")
    from studies.arm.study_file import read_study

    write_report(out / REPORT, format_report(read_study(out / STUDY), a.resamples, 0, read_curves(out / STUDY)))
    note("report written")
