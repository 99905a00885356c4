"""The batched MJX writer: a Panda tracks LASA waypoints with IK + position servos.

Playground style, but with the model passed in (never jit-captured, docs/environment.md,
pitfall 5): ``reset(params, rng, start)`` and ``step(params, state, waypoint)`` are pure
functions of pytrees; ``jax.vmap`` them at the outermost call for a batch of arms.

Timing: one LASA point is one control step of ``ctrl_dt = 0.01 s`` (a 1000-point demo
takes 10 s), made of ``ctrl_dt / timestep = 5`` physics steps of 2 ms (``lax.scan``).
Each control step: waypoint (LASA units) -> board target (m) -> ``ik_iterations`` DLS
steps warm-started from the previous IK solution -> joint noise (``JointNoise``) ->
position targets -> physics (``mjx.step`` with its tree recursions in straight-line code,
:mod:`esl_mjx.sim.physics`) -> pen tip (:mod:`esl_mjx.sim.chain`) projected on the board,
back in LASA units.

Velocity feedforward: a position servo ``kp (u - q) - kv q'`` on a joint with damping ``b`` trails
a target moving at ``v`` by ``(kv + b) v / kp`` (:func:`servo_lag`: 60 ms on joints 1-4 of
Menagerie's Panda; its pen trails a replayed demo by 5 control steps). So the target ``u`` leads the
IK solution by ``(kv + b) / kp`` times its velocity, and the pen is at waypoint ``t`` after step
``t``. Fréchet does not see a lag, the closed loop does: it feeds the pen, not the policy's plan,
so a policy that keeps no state (FF) restarts every chunk that far back and its drawing falls
further behind at every query (``WriterConfig.velocity_feedforward=False`` keeps the lagging servo).

Everything is reverse-differentiable: no contacts or limit constraints in the default
model, IK is a fixed number of 7x7 solves, substeps are a scan (see :func:`rollout`).
Bad inputs never turn into silent NaNs: a non-finite waypoint holds the previous target
and raises the ``invalid_waypoint`` flag; an IK residual above ``unreachable_tol`` (or a
waypoint off the board region) raises ``unreachable``; flags are per arm and per step.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

import robots
import robots.errors
from esl_mjx.sim import chain, ik, physics
from esl_mjx.sim.board import BoardMapping
from esl_mjx.errors import InvalidConfigError, MenagerieModelMissingError
from esl_mjx.sim.joint_noise import JointNoise, perturb

__all__ = ["SCOPES", "WriterConfig", "WriterParams", "WriterState", "Trace", "Writer", "default_config", "check_waypoints", "get_writer",
           "build_writer", "robot_model", "require_menagerie", "servo_lag"]
# The jax.named_scope of each part of Writer.step (physics.SCOPES inside "physics"): for profiles and
# bench.hlo.hlo_executed.
SCOPES = ("ik", "noise", "physics", "pen")


@dataclasses.dataclass(frozen=True)
class WriterConfig:
    """Static settings of the writer (hashable; a fresh one per :func:`default_config`)."""

    ctrl_dt: float = 0.01  # s per LASA point
    timestep: float = robots.TIMESTEP  # s per physics step
    ik_iterations: int = 2  # DLS steps per control step
    reset_ik_iterations: int = 40  # DLS steps from HOME_QPOS to the start point
    ik: ik.IKConfig = dataclasses.field(default_factory=ik.IKConfig)
    mapping: BoardMapping = dataclasses.field(default_factory=BoardMapping)
    qpos_noise: float = 0.0  # rad, default JointNoise of params()
    ctrl_noise: float = 0.0  # rad
    contacts: bool = False  # pen/board contact (off: differentiable configuration)
    unreachable_tol: float = 0.005  # m, IK residual that flags a target unreachable
    # Unroll the IK iterations and physics substeps of a control step into straight-line code:
    # the same numbers, no inner loops (a GPU launches fewer, longer runs of kernels).
    unroll: bool = False
    velocity_feedforward: bool = True  # position targets lead by the servo lag (module docstring)
    # mjx.step itself for the physics (MJX's generic kinematics inside): the reference of
    # esl_mjx.sim.physics.step, the same numbers in a larger program (docs/benchmarks.md).
    mjx_step: bool = False
    # Recompute each physics substep's internals in the backward pass instead of stacking them for it
    # (jax.checkpoint; the same numbers; fewer kernels per gradient step: docs/benchmarks.md).
    remat_substeps: bool = True

    @property
    def substeps(self) -> int:
        return int(round(self.ctrl_dt / self.timestep))

    def __post_init__(self):
        n = self.ctrl_dt / self.timestep
        if not (self.timestep > 0 and n >= 1 and abs(n - round(n)) < 1e-6):
            raise InvalidConfigError(
                f"ctrl_dt={self.ctrl_dt!r} must be a positive multiple of timestep={self.timestep!r}"
            )
        for name in ("ik_iterations", "reset_ik_iterations"):
            if int(getattr(self, name)) < 1:
                raise InvalidConfigError(f"WriterConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        if not self.unreachable_tol > 0:
            raise InvalidConfigError(f"WriterConfig.unreachable_tol must be > 0, got {self.unreachable_tol!r}")


def default_config(**overrides) -> WriterConfig:
    """A new default configuration, with ``overrides`` applied."""
    return dataclasses.replace(WriterConfig(), **overrides)


def robot_model(**kwargs) -> mujoco.MjModel:
    """:func:`robots.load_model` (same keyword arguments); a missing Menagerie model is esl_mjx's
    :class:`MenagerieModelMissingError` (``robots`` stands alone with its own error type)."""
    try:
        return robots.load_model(**kwargs)
    except robots.errors.RobotModelError as e:
        raise MenagerieModelMissingError(str(e)) from e


def require_menagerie() -> None:
    """Checks, before any compute, that Menagerie's Panda is there offline (typed error if not)."""
    try:
        robots.panda_spec()
    except robots.errors.RobotModelError as e:
        raise MenagerieModelMissingError(str(e)) from e


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class WriterParams:
    """Everything array-valued a jitted step needs: pass it, don't capture it."""

    model: mjx.Model
    problem: ik.IKProblem
    noise: JointNoise


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class WriterState:
    """One arm's state (add a leading batch axis with ``vmap``)."""

    data: mjx.Data
    q_ref: jax.Array  # (nq,) last IK solution (the noise-free position targets)
    target: jax.Array  # (3,) last valid pen-tip target, metres
    pen: jax.Array  # (2,) pen tip projected on the board, LASA units
    rng: jax.Array  # PRNG key
    metrics: dict  # ik_error (m), pen_height (m), unreachable, invalid_waypoint (sticky bools)

    def replace(self, **kw) -> WriterState:
        return dataclasses.replace(self, **kw)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trace:
    """Per-step outputs of :meth:`Writer.rollout` (time axis first)."""

    pen: jax.Array  # (T, 2) LASA units
    qpos: jax.Array  # (T, nq)
    ik_error: jax.Array  # (T,) metres
    unreachable: jax.Array  # (T,) bool
    invalid_waypoint: jax.Array  # (T,) bool


class Writer:
    """The writer environment: static ids and config; arrays go in :class:`WriterParams`.

    Args:
      config: a :class:`WriterConfig`; ``None`` is :func:`default_config`.
      mj_model: a compiled writer model (e.g. from a stripped standalone XML); ``None``
        builds it from Menagerie with :func:`robots.load_model` (meshes stripped:
        identical dynamics, fast to put on the device).
    """

    def __init__(self, config: WriterConfig | None = None, mj_model: mujoco.MjModel | None = None):
        self.config = config or default_config()
        c = self.config
        if mj_model is None:
            mj_model = robot_model(
                visual_meshes=False, contacts=c.contacts, timestep=c.timestep,
                board_height=c.mapping.board_height,
            )  # fmt: skip
        if abs(mj_model.opt.timestep - c.timestep) > 1e-12:
            raise InvalidConfigError(f"model timestep {mj_model.opt.timestep} != config timestep {c.timestep}")
        if (mj_model.nq, mj_model.nu) != (len(robots.ARM_JOINTS), len(robots.ACTUATORS)):
            raise InvalidConfigError(f"expected the 7-joint writer model, got nq={mj_model.nq} nu={mj_model.nu}")
        physics.check_model(mj_model)
        self.mj_model = mj_model
        self.site_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, robots.PEN_TIP_SITE)
        if self.site_id < 0:
            raise InvalidConfigError(f"model has no site {robots.PEN_TIP_SITE!r}")
        self._problem = ik.make_problem(mj_model, robots.PEN_TIP_SITE, robots.HOME_QPOS, robots.PEN_DOWN)

    def params(self, qpos_noise: float | None = None, ctrl_noise: float | None = None) -> WriterParams:
        """Device arrays of the model, IK constants and noise scales (rad)."""
        c = self.config
        noise = JointNoise.create(
            c.qpos_noise if qpos_noise is None else qpos_noise, c.ctrl_noise if ctrl_noise is None else ctrl_noise
        )
        return WriterParams(model=mjx.put_model(self.mj_model), problem=self._problem, noise=noise)

    def _pen(self, params: WriterParams, qpos: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The pen tip at ``qpos`` on the board (LASA units) and its height above it (m)."""
        tip = chain.site_pose(params.problem.chain, qpos)[0]  # (3,)
        return self.config.mapping.to_lasa(tip), tip[2] - self.config.mapping.board_height

    def reset(self, params: WriterParams, rng: jax.Array, start: jax.Array) -> WriterState:
        """Arm at rest with the pen on LASA point ``start`` (2,) (IK from ``HOME_QPOS``)."""
        m, c = params.model, self.config
        d = mjx.make_data(m)
        target = c.mapping.to_board(start)
        q0 = jnp.asarray(robots.HOME_QPOS, d.qpos.dtype)
        q, err = ik.solve(q0, target, params.problem, c.ik, c.reset_ik_iterations)
        d = d.replace(qpos=q, ctrl=q)  # the physics step computes its kinematics from qpos
        pen, height = self._pen(params, q)
        bad = err > c.unreachable_tol
        metrics = dict(ik_error=err, pen_height=height, unreachable=bad, invalid_waypoint=jnp.asarray(False))
        return WriterState(data=d, q_ref=q, target=target, pen=pen, rng=rng, metrics=metrics)

    def step(self, params: WriterParams, state: WriterState, waypoint: jax.Array) -> WriterState:
        """One control step towards LASA ``waypoint`` (2,)."""
        m, c = params.model, self.config
        finite = jnp.all(jnp.isfinite(waypoint))
        safe_wp = jnp.where(finite, waypoint, 0.0)
        target = jnp.where(finite, c.mapping.to_board(safe_wp), state.target)  # (3,)
        on_board = c.mapping.contains(safe_wp) | ~finite
        with jax.named_scope("ik"):  # SCOPES
            q_ref, err = ik.solve(state.q_ref, target, params.problem, c.ik, c.ik_iterations, c.unroll)
        u = q_ref + servo_lag(m) * (q_ref - state.q_ref) / c.ctrl_dt if c.velocity_feedforward else q_ref
        rng, key = jax.random.split(state.rng)
        with jax.named_scope("noise"):
            qpos, ctrl = perturb(params.noise, key, state.data.qpos, u)
        d = state.data.replace(qpos=qpos, ctrl=ctrl)
        with jax.named_scope("physics"):
            d = self._substeps(m, d)
        with jax.named_scope("pen"):
            pen, height = self._pen(params, d.qpos)  # the pen at the final qpos
        unreachable = (err > c.unreachable_tol) | ~on_board
        metrics = dict(
            ik_error=err, pen_height=height,
            unreachable=state.metrics["unreachable"] | unreachable,
            invalid_waypoint=state.metrics["invalid_waypoint"] | ~finite,
        )  # fmt: skip
        return WriterState(data=d, q_ref=q_ref, target=target, pen=pen, rng=rng, metrics=metrics)

    def _substeps(self, m: mjx.Model, d: mjx.Data) -> mjx.Data:
        """``substeps`` physics steps from ``d``. The loop carries only the state a step reads (every other
        field of ``mjx.Data`` it recomputes first), and the last step runs outside it to give the whole
        ``Data``: the same numbers as a loop over ``Data``. With ``remat_substeps`` the loop's body is a
        ``jax.checkpoint``, so the backward pass stacks only that carry per substep."""
        c = self.config
        physics_step = mjx.step if c.mjx_step else physics.step

        def state(d):
            return d.qpos, d.qvel, d.act, d.time, d.qacc_warmstart

        def full(s):
            return d.replace(qpos=s[0], qvel=s[1], act=s[2], time=s[3], qacc_warmstart=s[4])

        def body(s, _):
            return state(physics_step(m, full(s))), None

        s, _ = jax.lax.scan(jax.checkpoint(body) if c.remat_substeps else body, state(d), None,
                            length=c.substeps - 1, unroll=c.unroll)
        return physics_step(m, full(s))

    def rollout(self, params: WriterParams, state: WriterState, waypoints: jax.Array) -> tuple[WriterState, Trace]:
        """Replays LASA ``waypoints`` (T, 2) with ``lax.scan``: final state and a (T, ...) trace.

        The per-step ``unreachable`` flag is that step's own (not sticky).
        """

        def body(s, wp):
            s2 = self.step(params, s, wp)
            fresh = (s2.metrics["ik_error"] > self.config.unreachable_tol) | ~self.config.mapping.contains(
                jnp.where(jnp.isfinite(wp), wp, 0.0)
            )
            out = Trace(s2.pen, s2.data.qpos, s2.metrics["ik_error"], fresh, ~jnp.all(jnp.isfinite(wp)))
            return s2, out

        return jax.lax.scan(body, state, waypoints)

    def replay_one(self, params: WriterParams, rng: jax.Array, waypoints: jax.Array) -> Trace:
        """Reset on ``waypoints[0]`` then :meth:`rollout` all of ``waypoints`` (T, 2)."""
        return self.rollout(params, self.reset(params, rng, waypoints[0]), waypoints)[1]

    @functools.cached_property
    def replay(self):
        """Jitted, batched :meth:`replay_one`: ``(params, rngs (B,), waypoints (B, T, 2)) -> Trace``
        with (B, T, ...) leaves; compiled once per shape and shared by every caller."""
        return jax.jit(jax.vmap(self.replay_one, in_axes=(None, 0, 0)))


def servo_lag(m: mjx.Model) -> jax.Array:
    """(nu,) seconds a position actuator trails a ramp of its joint: ``(kv + damping) / kp``."""
    damping = m.dof_damping[m.jnt_dofadr[m.actuator_trnid[:, 0]]]
    return (damping - m.actuator_biasprm[:, 2]) / m.actuator_gainprm[:, 0]


@functools.lru_cache(maxsize=8)
def get_writer(config: WriterConfig | None = None) -> Writer:
    """A shared :class:`Writer` per configuration (so compiled replays are reused)."""
    return Writer(config)


def build_writer(model_xml: str | None = None, **overrides) -> Writer:
    """The writer of a command line: from a stripped standalone XML if given (machines without
    Menagerie), else Menagerie's Panda (shared per configuration, :func:`get_writer`). A ``timestep``
    override replaces the XML's own (the model is otherwise the same; see ``bench.sim_throughput``)."""
    wcfg = default_config(**overrides)
    if model_xml is None:
        return get_writer(wcfg)
    try:
        mj = mujoco.MjModel.from_xml_path(str(model_xml))
    except (ValueError, OSError) as e:
        raise InvalidConfigError(f"cannot load --model-xml {str(model_xml)!r}: {e}") from None
    if "timestep" in overrides:
        mj.opt.timestep = wcfg.timestep
    return Writer(wcfg, mj_model=mj)


def check_waypoints(mapping: BoardMapping, waypoints) -> np.ndarray:
    """Host-side validation before compute: finite, (..., 2), inside the board region."""
    mapping.check(waypoints)
    return np.asarray(waypoints, dtype=np.float32)
