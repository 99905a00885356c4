"""Robot models composed in code with ``mujoco.MjSpec`` (the one place that knows names)."""

from robots.panda_writer import (  # noqa: F401
    ACTUATORS, ARM_JOINTS, BOARD_CENTER, BOARD_GEOM, BOARD_HALF_SIZE, BOARD_HEIGHT, HOME_QPOS,
    PEN_DOWN, PEN_TIP_GEOM, PEN_TIP_RADIUS, PEN_TIP_SITE, TIMESTEP, build_spec, load_model, mesh_assets,
    panda_spec, to_xml, write_stripped_xml,
)  # fmt: skip
from robots.errors import MenagerieModelMissingError, RobotModelError  # noqa: F401
from robots.panda_writer import __all__ as _scene

__all__ = [*_scene, "RobotModelError", "MenagerieModelMissingError"]
