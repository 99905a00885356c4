"""The writer scene: composition, stripped XML, dm_control mjcf, pen/board contact, errors."""

import mujoco
import numpy as np
import pytest

import robots
from robots.errors import MenagerieModelMissingError, RobotModelError


@pytest.fixture(scope="module")
def full():
    return robots.load_model()


@pytest.fixture(scope="module")
def stripped():
    return robots.load_model(visual_meshes=False)


def _site(m, d):
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, robots.PEN_TIP_SITE)
    return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()


def test_structure(full, stripped):
    for m in (full, stripped):
        assert (m.nq, m.nv, m.nu) == (7, 7, 7)
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
        assert tuple(names) == robots.ARM_JOINTS
    assert full.nmesh > 40 and stripped.nmesh == 0
    # Only the pen tip and the board can collide.
    colliding = {mujoco.mj_id2name(full, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(full.ngeom)
                 if full.geom_contype[i] or full.geom_conaffinity[i]}  # fmt: skip
    assert colliding == {robots.PEN_TIP_GEOM, robots.BOARD_GEOM}


def test_home_pose_puts_the_pen_down_on_the_board_centre(stripped):
    d = mujoco.MjData(stripped)
    d.qpos[:] = robots.HOME_QPOS
    mujoco.mj_forward(stripped, d)
    pos, rot = _site(stripped, d)
    np.testing.assert_allclose(pos, [robots.BOARD_CENTER[0], robots.BOARD_CENTER[1], robots.BOARD_HEIGHT], atol=1e-3)
    np.testing.assert_allclose(rot, robots.PEN_DOWN, atol=1e-3)


def test_meshes_do_not_change_dynamics(full, stripped):
    """Same controls, same trajectory with and without visual meshes (explicit inertials)."""
    ds = [mujoco.MjData(m) for m in (full, stripped)]
    rng = np.random.default_rng(0)
    for d in ds:
        d.qpos[:] = robots.HOME_QPOS
    for _ in range(200):
        u = robots.HOME_QPOS + rng.normal(0, 0.05, 7)
        for m, d in zip((full, stripped), ds):
            d.ctrl[:] = u
            mujoco.mj_step(m, d)
    np.testing.assert_allclose(ds[0].qpos, ds[1].qpos, atol=1e-12)
    assert np.abs(ds[0].qpos - robots.HOME_QPOS).max() > 1e-3  # it did move


def test_gravity_compensated_arm_holds_its_pose(stripped):
    d = mujoco.MjData(stripped)
    d.qpos[:] = d.ctrl[:] = robots.HOME_QPOS
    for _ in range(500):
        mujoco.mj_step(stripped, d)
    np.testing.assert_allclose(d.qpos, robots.HOME_QPOS, atol=1e-6)


def test_stripped_xml_is_standalone(tmp_path, stripped):
    path = robots.write_stripped_xml(tmp_path / "writer.xml")
    text = path.read_text()
    assert "<mesh" not in text and len(text) < 20_000
    assert [p.name for p in tmp_path.iterdir()] == ["writer.xml"]  # written atomically: no temporary left
    m = mujoco.MjModel.from_xml_path(str(path))
    assert (m.nq, m.nu, m.nmesh) == (7, 7, 0)
    # MjSpec.to_xml prints 6 significant digits: a ~1e-6 relative change, no more.
    np.testing.assert_allclose(m.body_mass, stripped.body_mass, rtol=1e-5)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_dm_control_mjcf_loads_the_full_scene(full):
    from dm_control import mjcf

    spec = robots.build_spec()
    xml = robots.to_xml(spec)
    model = mjcf.from_xml_string(xml, assets=robots.mesh_assets(spec))
    physics = mjcf.Physics.from_mjcf_model(model)
    assert (physics.model.nq, physics.model.nmesh) == (7, full.nmesh)
    assert model.find("site", robots.PEN_TIP_SITE) is not None


def test_pen_tip_touches_the_board_when_contacts_are_on():
    m = robots.load_model(visual_meshes=False, contacts=True)
    d = mujoco.MjData(m)
    d.qpos[:] = robots.HOME_QPOS
    d.qpos[1] += 0.01  # lean forward: the tip dips below the surface
    mujoco.mj_forward(m, d)
    assert _site(m, d)[0][2] < robots.BOARD_HEIGHT
    pairs = {tuple(sorted(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in c.geom)) for c in d.contact[: d.ncon]}
    assert pairs == {tuple(sorted((robots.PEN_TIP_GEOM, robots.BOARD_GEOM)))}


def test_missing_menagerie_is_a_typed_error(monkeypatch, tmp_path):
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(MenagerieModelMissingError, match="franka_emika_panda"):
        robots.load_model()
    monkeypatch.delenv("MENAGERIE_ROOT")
    monkeypatch.setenv("MENAGERIE_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.raises(MenagerieModelMissingError, match="MENAGERIE_ROOT"):
        robots.load_model()


def test_robots_errors_are_its_own_and_the_library_wraps_them(monkeypatch, tmp_path):
    """robots imports no esl_mjx (its error is not an EslMjxError); tasks turns it into esl_mjx's typed
    error, which the command lines print as one line."""
    from esl_mjx import errors
    from tasks.physics import compiled_model

    assert issubclass(MenagerieModelMissingError, (RobotModelError, FileNotFoundError))
    assert not issubclass(MenagerieModelMissingError, errors.EslMjxError)
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(errors.MenagerieModelMissingError, match="franka_emika_panda") as e:
        compiled_model.__wrapped__(visual_meshes=False)  # past the per-configuration cache
    assert isinstance(e.value.__cause__, MenagerieModelMissingError)
