"""Tests of robots_nash.physics.scene: naming, colours, determinism, marker placement, knobs, input checks."""
from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from robots_nash.errors import ParameterError
from robots_nash.physics.scene import build_scene, palette

OBJ = mujoco.mjtObj


def names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) for i in range(count)]


@pytest.mark.parametrize("dim", [1, 2])
def test_every_element_named_by_pattern_and_unique(dim):
    n = 4
    s = build_scene(n, dim, ne_positions=np.ones((n, dim)), targets=np.zeros((n, dim)))
    m = s.model
    axes = "xy"[:dim]
    expected = {
        (OBJ.mjOBJ_BODY, m.nbody): ["world"] + [f"robot_{i}" for i in range(n)],
        (OBJ.mjOBJ_JOINT, m.njnt): [f"robot_{i}_{a}" for i in range(n) for a in axes],
        (OBJ.mjOBJ_ACTUATOR, m.nu): [f"robot_{i}_a{a}" for i in range(n) for a in axes],
        (OBJ.mjOBJ_SITE, m.nsite): [f"robot_{i}_site" for i in range(n)],
        (OBJ.mjOBJ_CAMERA, m.ncam): ["top", "persp"],
    }
    for (kind, count), want in expected.items():
        got = names(m, kind, count)
        assert got == want, kind
    geoms = names(m, OBJ.mjOBJ_GEOM, m.ngeom)
    assert all(geoms) and len(set(geoms)) == len(geoms)
    pattern = r"floor|robot_\d+_geom|ne_\d+|target_\d+" + (r"|rail_\d+" if dim == 1 else "")
    assert all(re.fullmatch(pattern, g) for g in geoms), geoms
    assert sum(g.startswith("ne_") for g in geoms) == n
    assert sum(g.startswith("rail_") for g in geoms) == (n if dim == 1 else 0)
    assert m.nq == m.nv == n * dim  # nothing but the robots' slide joints


@pytest.mark.parametrize("n", [2, 5, 10, 11, 40])
def test_colours_distinct_and_applied(n):
    s = build_scene(n, 2)
    rgb = np.round(s.colors[:, :3], 3)
    assert len(np.unique(rgb, axis=0)) == n
    np.testing.assert_allclose(s.model.geom_rgba[s.geom_ids], s.colors, atol=1e-6)
    np.testing.assert_array_equal(palette(n), s.colors)


def test_building_twice_gives_identical_xml():
    kwargs = dict(scale=0.3, offset=[1.0, -0.5], ne_positions=np.arange(10.0).reshape(5, 2),
                  targets=np.ones((3, 2)), ctrl_limit=2.0, damping=0.1, friction=0.05,
                  collisions=True, integrator="Euler")
    a, b = build_scene(5, 2, **kwargs), build_scene(5, 2, **kwargs)
    assert a.spec.to_xml() == b.spec.to_xml()
    # The XML is a complete model on its own.
    assert mujoco.MjSpec.from_string(a.spec.to_xml()).compile().nu == a.model.nu


def test_markers_at_scaled_positions_planar():
    scale, offset = 0.5, np.array([1.0, -2.0])
    ne = np.array([[0.0, 0.0], [1.0, 2.0], [-3.0, 0.5]])
    tg = np.array([[2.0, 2.0], [-1.0, -1.0], [0.0, 1.0], [4.0, 0.0]])
    s = build_scene(3, 2, scale=scale, offset=offset, ne_positions=ne, targets=tg)
    d = mujoco.MjData(s.model)
    mujoco.mj_forward(s.model, d)
    np.testing.assert_allclose(d.geom_xpos[s.ne_geom_ids][:, :2], scale * ne + offset, atol=1e-12)
    np.testing.assert_allclose(d.geom_xpos[s.target_geom_ids][:, :2], scale * tg + offset,
                               atol=1e-12)
    np.testing.assert_allclose(d.geom_xpos[s.ne_geom_ids][:, 2], s.z_m)
    # Ghosts are translucent and never collide.
    assert np.all(s.model.geom_rgba[s.ne_geom_ids, 3] < 1)
    assert np.all(s.model.geom_contype[s.ne_geom_ids] == 0)
    assert np.all(s.model.geom_conaffinity[s.target_geom_ids] == 0)
    # All markers lie inside the top camera's view.
    inside = np.abs(scale * np.vstack([ne, tg]) + offset - s.arena_center_m)
    assert np.all(inside < s.arena_half_size_m)


def test_markers_on_rails_in_one_dimension():
    scale, offset, spacing = 2.0, 0.5, 0.4
    ne = np.array([[0.1], [0.2], [0.3]])
    s = build_scene(3, 1, scale=scale, offset=offset, rail_spacing_m=spacing, ne_positions=ne,
                    targets=np.zeros((3, 1)))
    np.testing.assert_allclose(s.rail_y_m, [-spacing, 0.0, spacing])
    pos = s.model.geom_pos[s.ne_geom_ids]
    np.testing.assert_allclose(pos[:, 0], scale * ne[:, 0] + offset)
    np.testing.assert_allclose(pos[:, 1], s.rail_y_m)
    np.testing.assert_allclose(s.model.geom_pos[s.target_geom_ids][:, :2],
                               np.column_stack([np.full(3, offset), s.rail_y_m]))
    rails = [mujoco.mj_name2id(s.model, OBJ.mjOBJ_GEOM, f"rail_{i}") for i in range(3)]
    assert np.all(s.model.geom_contype[rails] == 0)
    np.testing.assert_allclose(s.model.body_pos[s.body_ids][:, 1], s.rail_y_m)


def test_cameras_and_visual_settings():
    s = build_scene(3, 2, ne_positions=[[3.0, 0.0], [-1.0, 2.0], [0.0, 0.0]])
    m, top, persp = s.model, s.camera_ids["top"], s.camera_ids["persp"]
    assert m.cam_projection[top] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    assert m.cam_projection[persp] == mujoco.mjtProjection.mjPROJ_PERSPECTIVE
    assert m.cam_fovy[top] == pytest.approx(2 * s.arena_half_size_m)
    np.testing.assert_allclose(m.cam_pos[top][:2], s.arena_center_m)
    assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (1920, 1080)
    assert m.vis.quality.offsamples == 0 and m.vis.quality.shadowsize == 0


def test_physical_parameters_and_knobs_in_model():
    mass, scale = 2.5, 0.4
    plain = build_scene(2, 2, mass_kg=mass, scale=scale)
    assert plain.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert np.all(plain.model.geom_contype == 0) and np.all(plain.model.geom_conaffinity == 0)
    np.testing.assert_allclose(plain.model.body_mass[plain.body_ids], mass)
    np.testing.assert_allclose(plain.model.actuator_gear[:, 0], mass * scale)
    assert not plain.model.actuator_ctrllimited.any()
    assert not plain.model.dof_damping.any() and not plain.model.dof_frictionloss.any()
    assert plain.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4

    knobs = build_scene(2, 2, ctrl_limit=1.5, damping=0.7, friction=0.2, collisions=True,
                        integrator="euler", timestep_s=0.002)
    m = knobs.model
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-1.5, 1.5]] * 4)
    np.testing.assert_allclose(m.dof_damping, 0.7)
    np.testing.assert_allclose(m.dof_frictionloss, 0.2)
    assert not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert np.all(m.geom_contype[knobs.geom_ids] == 1)
    floor = mujoco.mj_name2id(m, OBJ.mjOBJ_GEOM, "floor")
    assert m.geom_contype[floor] == 0 and m.geom_conaffinity[floor] == 0
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER and m.opt.timestep == 0.002


@pytest.mark.parametrize("kwargs, name", [
    (dict(n_agents=0, dim=2), "n_agents"),
    (dict(n_agents=2.5, dim=2), "n_agents"),
    (dict(n_agents=2, dim=3), "dim"),
    (dict(n_agents=2, dim=2, scale=-1.0), "scale"),
    (dict(n_agents=2, dim=2, offset=[1.0, 2.0, 3.0]), "offset"),
    (dict(n_agents=2, dim=2, ne_positions=np.zeros((3, 2))), "ne_positions"),
    (dict(n_agents=2, dim=2, targets=np.zeros((3, 1))), "targets"),
    (dict(n_agents=2, dim=1, targets=np.zeros((3, 1))), "targets"),
    (dict(n_agents=2, dim=2, colors=np.zeros((3, 3))), "colors"),
    (dict(n_agents=2, dim=2, colors=np.full((2, 3), 2.0)), "colors"),
    (dict(n_agents=2, dim=2, integrator="verlet"), "integrator"),
    (dict(n_agents=2, dim=2, ctrl_limit=0.0), "ctrl_limit"),
    (dict(n_agents=2, dim=2, damping=-1.0), "damping"),
    (dict(n_agents=2, dim=2, friction=np.nan), "friction"),
    (dict(n_agents=2, dim=2, timestep_s=0.0), "timestep_s"),
    (dict(n_agents=2, dim=2, robot_radius_m=-0.1), "robot_radius_m"),
])
def test_bad_input_raises_parameter_error(kwargs, name):
    with pytest.raises(ParameterError, match=f"^{name}: expected"):
        build_scene(**kwargs)
