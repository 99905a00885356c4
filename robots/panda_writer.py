"""The writer scene: Menagerie's Panda holding a pen over a writing board, built with MjSpec.

This module is the one place that knows joint, site, geom and body names. It starts from
Menagerie's ``mjx_panda.xml`` (resolved through the ``mujoco_menagerie`` package, offline
via ``MENAGERIE_ROOT``) and, in code:

- removes the finger joints, their equality and actuator (the fingers stay, welded shut),
  so the arm has exactly 7 joints and 7 position actuators (``nq == nv == nu == 7``);
- deletes every collision geom of the arm (group 3); the only contact pair left is the
  pen tip (a sphere) against the board (a box): MJX compiles it in seconds;
- turns on gravity compensation on every arm body (as the Panda's own controller does),
  so the position servos track without a gravity sag;
- adds the pen (capsule shaft, sphere tip, site ``pen_tip`` at the very tip, z-axis
  along the pen) on the hand, and the board (a box whose top is at ``board_height``);
- optionally strips all mesh geoms and meshes (``visual_meshes=False``): dynamics are
  unchanged (every body has an explicit inertial), and the XML is then standalone.

>>> import robots
>>> m = robots.load_model(visual_meshes=False)
>>> (m.nq, m.nv, m.nu, m.nmesh)
(7, 7, 7, 0)
"""

from __future__ import annotations

import os
import pathlib
import tempfile

import mujoco
import numpy as np

from robots.errors import MenagerieModelMissingError

__all__ = [
    "ARM_JOINTS", "ACTUATORS", "PEN_TIP_SITE", "PEN_TIP_GEOM", "BOARD_GEOM", "HOME_QPOS",
    "PEN_DOWN", "BOARD_HEIGHT", "BOARD_CENTER", "BOARD_HALF_SIZE", "PEN_TIP_RADIUS", "TIMESTEP",
    "panda_spec", "build_spec", "load_model", "to_xml", "write_stripped_xml", "mesh_assets",
]  # fmt: skip

ROBOT = "franka_emika_panda"
ENTRY = "mjx_panda"
ARM_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
ACTUATORS: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))
PEN_TIP_SITE = "pen_tip"
PEN_TIP_GEOM = "pen_tip"
BOARD_GEOM = "board"
# Pen down over the middle of the board; the IK warm start and the posture target.
HOME_QPOS = np.array([0.0, -0.2791, 0.0, -2.4056, 0.0, 2.1265, 0.7854])  # (7,)
# Target orientation of the pen-tip site: its z-axis (along the pen) points down.
PEN_DOWN = np.diag([1.0, -1.0, -1.0])  # (3, 3)
# m, top surface of the board in the robot's base frame. With the pen down, mink reaches
# every corner of the region in <= 6 steps from HOME_QPOS, >= 0.59 rad from any joint limit.
BOARD_HEIGHT = 0.25
BOARD_CENTER = (0.45, 0.0)  # m, centre of the authors' region x in [0.3, 0.6], y in [-0.3, 0.3]
BOARD_HALF_SIZE = (0.20, 0.36, 0.01)  # m, a little larger than the region
PEN_TIP_RADIUS = 0.004  # m
PEN_LENGTH = 0.12  # m, shaft + tip beyond _PEN_BASE_Z in the hand frame
TIMESTEP = 0.002  # s, physics step
_PEN_BASE_Z = 0.05  # m, where the shaft starts inside the (closed) fingers
_CONTACT_BIT = 2  # contype/conaffinity bit of the pen tip and the board only


# How to get the model, in the one line a missing one is reported in.
_FIX = (f"set MENAGERIE_ROOT to a mujoco_menagerie checkout holding {ROBOT}/ (e.g. ../shared/menagerie), "
        f"or, online and with MENAGERIE_ROOT unset, cache it once: python -m mujoco_menagerie prefetch {ROBOT}")


def panda_spec() -> mujoco.MjSpec:
    """Menagerie's ``mjx_panda.xml`` as an editable spec; typed error if it is not there.

    Never downloads: without ``MENAGERIE_ROOT`` only an already cached copy is used.
    """
    try:
        import mujoco_menagerie
    except ImportError as e:
        raise MenagerieModelMissingError(
            "package 'mujoco_menagerie' is not installed; install it or pass a standalone XML"
        ) from e
    robot = mujoco_menagerie.get(ROBOT)
    cache = mujoco_menagerie.Cache()
    if cache.root is None and not cache.is_cached(robot):
        raise MenagerieModelMissingError(
            f"Menagerie model {ROBOT!r} is not available offline (MENAGERIE_ROOT={os.environ.get('MENAGERIE_ROOT')!r}, "
            f"not in the cache {str(cache.dir)!r}); {_FIX}"
        )
    try:
        return robot.spec(ENTRY, cache)
    except (mujoco_menagerie.MenagerieError, FileNotFoundError, ValueError) as e:
        raise MenagerieModelMissingError(f"cannot load Menagerie model {ROBOT}/{ENTRY}: {e}; {_FIX}") from e


def _strip_fingers(spec: mujoco.MjSpec) -> None:
    for eq in list(spec.equalities):
        spec.delete(eq)
    for act in list(spec.actuators):
        if act.name not in ACTUATORS:
            spec.delete(act)
    for jnt in list(spec.joints):
        if jnt.name not in ARM_JOINTS:
            spec.delete(jnt)


def _strip_geoms(spec: mujoco.MjSpec, visual_meshes: bool) -> None:
    for geom in list(spec.geoms):
        is_mesh = geom.type == mujoco.mjtGeom.mjGEOM_MESH
        if geom.group == 3 or (is_mesh and not visual_meshes):
            spec.delete(geom)
        else:
            geom.contype, geom.conaffinity = 0, 0
    used = {g.meshname for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)


def _add_pen(spec: mujoco.MjSpec) -> None:
    hand = spec.body("hand")
    pen = hand.add_body(name="pen")
    pen.explicitinertial = True
    pen.mass, pen.ipos, pen.inertia = 0.02, [0, 0, 0.1], [2e-5, 2e-5, 1e-6]
    tip_z = _PEN_BASE_Z + PEN_LENGTH
    pen.add_geom(
        name="pen_shaft", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.006, 0, 0],
        fromto=[0, 0, _PEN_BASE_Z, 0, 0, tip_z - 2 * PEN_TIP_RADIUS],
        rgba=[0.1, 0.2, 0.7, 1], contype=0, conaffinity=0, group=1,
    )  # fmt: skip
    pen.add_geom(
        name=PEN_TIP_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[PEN_TIP_RADIUS, 0, 0],
        pos=[0, 0, tip_z - PEN_TIP_RADIUS], rgba=[0.05, 0.05, 0.05, 1],
        contype=_CONTACT_BIT, conaffinity=_CONTACT_BIT, condim=3, friction=[0.2, 0.005, 0.0001],
    )  # fmt: skip
    pen.add_site(name=PEN_TIP_SITE, pos=[0, 0, tip_z], size=[0.003, 0, 0])


def _add_board(spec: mujoco.MjSpec, board_height: float) -> None:
    hx, hy, hz = BOARD_HALF_SIZE
    spec.worldbody.add_geom(
        name=BOARD_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz],
        pos=[BOARD_CENTER[0], BOARD_CENTER[1], board_height - hz], rgba=[0.95, 0.95, 0.9, 1],
        contype=_CONTACT_BIT, conaffinity=_CONTACT_BIT, condim=3, friction=[0.2, 0.005, 0.0001],
    )  # fmt: skip
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
        rgba=[0.3, 0.35, 0.4, 1], contype=0, conaffinity=0,
    )  # fmt: skip
    spec.worldbody.add_camera(name="board_cam", pos=[1.3, 0.0, 1.0], xyaxes=[0, 1, 0, -0.55, 0, 0.83])


def build_spec(
    *, visual_meshes: bool = True, contacts: bool = False, joint_limits: bool = False,
    board_height: float = BOARD_HEIGHT, timestep: float = TIMESTEP,
) -> mujoco.MjSpec:
    """The writer scene as a spec (a fresh one per call: callers may edit it).

    Args:
      visual_meshes: keep the visual mesh geoms (for rendering); ``False`` strips every
        mesh, giving a standalone XML of a few KB with identical dynamics.
      contacts: enable the pen-tip/board contact. Off by default: the differentiable
        configuration (docs/environment.md, pitfall 3) needs no constraints.
      joint_limits: enforce joint limits as constraints in the simulation. Off by default
        (no constraint rows at all: cheap and differentiable); the IK keeps every position
        target inside the limits instead.
      board_height: z of the board's top surface in metres.
      timestep: physics step in seconds.
    """
    spec = panda_spec()
    spec.modelname = "panda_writer"
    _strip_fingers(spec)
    _strip_geoms(spec, visual_meshes)
    for body in spec.bodies:
        if body.name not in ("world",):
            body.gravcomp = 1.0
    _add_pen(spec)
    for body in spec.bodies:
        if body.name == "pen":
            body.gravcomp = 1.0
    _add_board(spec, board_height)
    opt = spec.option
    opt.timestep = timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.iterations, opt.ls_iterations = 1, 4  # one solver iteration: reverse-differentiable
    if not contacts:
        opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    if not joint_limits:
        opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    spec.add_key(name="home", qpos=HOME_QPOS.tolist(), ctrl=HOME_QPOS.tolist())
    return spec


def load_model(**kwargs) -> mujoco.MjModel:
    """Compiles :func:`build_spec` (same keyword arguments)."""
    return build_spec(**kwargs).compile()


def mesh_assets(spec: mujoco.MjSpec) -> dict[str, bytes]:
    """``{file name: bytes}`` of the meshes ``spec`` uses, for ``from_xml_string``/``mjcf``."""
    root = pathlib.Path(spec.modelfiledir) / spec.meshdir
    return {m.file: (root / m.file).read_bytes() for m in spec.meshes}


def to_xml(spec: mujoco.MjSpec) -> str:
    """``spec.to_xml()`` after compiling (MjSpec needs a compile before export)."""
    spec.compile()
    return spec.to_xml()


def write_stripped_xml(path: str | os.PathLike, **kwargs) -> pathlib.Path:
    """Writes the mesh-free standalone writer XML (for machines without Menagerie).

    Keyword arguments go to :func:`build_spec` (``visual_meshes`` is forced off).
    ``MjSpec.to_xml`` prints 6 significant digits, so masses and inertias may differ from
    :func:`load_model`'s by ~1e-6 relative: fine for benchmarks, not bit-identical.
    """
    kwargs["visual_meshes"] = False
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp.", dir=path.parent)  # atomic: write, then rename
    try:
        with os.fdopen(fd, "w") as f:
            f.write(to_xml(build_spec(**kwargs)))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return path
