"""The esl_mjx task suite, in dm_control's conventions: ``load(domain, task)`` -> ``dm_env``.

One domain, ``panda_write`` (a Panda writing LASA shapes on a board, CPU MuJoCo + mink).
Task names are the 30 LASA spellings; aliases resolve (``"S"`` -> ``"Sshape"``).

>>> import tasks
>>> env = tasks.load("panda_write", "S", task_kwargs={"random": 0, "action_space": "pen"})
>>> env.task.shape, env.action_spec().shape, sorted(env.observation_spec())[:3]
('Sshape', (2,), ['joint_positions', 'joint_velocities', 'pen_height'])
>>> len(tasks.ALL_TASKS), tasks.ALL_TASKS[0]
(30, ('panda_write', 'Angle'))
"""

from __future__ import annotations

from dm_control.rl import control

from esl_mjx.data import lasa
from esl_mjx.errors import UnknownDomainError, UnknownShapeError, UnknownTaskError
from tasks import panda_write

__all__ = ["DOMAINS", "ALL_TASKS", "TAGS", "load", "tagged", "resolve_task"]

DOMAINS = {"panda_write": panda_write}


def _tasks(tag: str | None = None) -> tuple[tuple[str, str], ...]:
    out = []
    for domain_name in sorted(DOMAINS):
        suite = DOMAINS[domain_name].SUITE
        names = suite.tagged(tag) if tag is not None else suite
        out.extend((domain_name, name) for name in names)
    return tuple(sorted(out, key=lambda dt: (dt[0], lasa.SHAPES.index(dt[1]))))


ALL_TASKS: tuple[tuple[str, str], ...] = _tasks()
TAGS: tuple[str, ...] = tuple(sorted({t for d in DOMAINS.values() for t in d.SUITE.tags()}))


def tagged(tag: str) -> tuple[tuple[str, str], ...]:
    """(domain, task) pairs carrying ``tag`` (e.g. ``"paper"``, ``"multi_model"``)."""
    if tag not in TAGS:
        raise UnknownTaskError(f"unknown tag {tag!r}; valid tags: {', '.join(TAGS)}")
    return _tasks(tag)


def resolve_task(domain_name: str, task_name: str) -> str:
    """The registered spelling of ``task_name`` in ``domain_name`` (LASA aliases accepted)."""
    if domain_name not in DOMAINS:
        raise UnknownDomainError(f"unknown domain {domain_name!r}; valid domains: {', '.join(sorted(DOMAINS))}")
    suite = DOMAINS[domain_name].SUITE
    try:
        name = lasa.resolve_name(task_name)
    except UnknownShapeError:
        name = None
    if name not in suite:
        raise UnknownTaskError(
            f"unknown task {task_name!r} in domain {domain_name!r}; valid tasks: {', '.join(suite)}"
        )
    return name


def load(
    domain_name: str, task_name: str, task_kwargs: dict | None = None,
    environment_kwargs: dict | None = None,
) -> control.Environment:  # fmt: skip
    """Builds the environment of ``task_name`` in ``domain_name`` (as ``dm_control.suite.load``).

    Args:
      domain_name: ``"panda_write"``.
      task_name: a LASA shape name or alias.
      task_kwargs: keyword arguments of the task (``random`` seed, ``action_space``,
        ``time_limit``, ``joint_noise``, ``demo`` ...; see ``tasks.panda_write``).
      environment_kwargs: keyword arguments of ``control.Environment`` (e.g.
        ``flat_observation``); the control timestep is fixed by the domain.
    """
    name = resolve_task(domain_name, task_name)
    kwargs = dict(task_kwargs or {})
    if environment_kwargs is not None:
        kwargs["environment_kwargs"] = environment_kwargs
    return DOMAINS[domain_name].SUITE[name](**kwargs)
