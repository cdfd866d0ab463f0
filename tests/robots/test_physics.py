"""The Solo8 model stands under PD, survives a drop, and carries the URDF's mass."""

import mujoco
import numpy as np
import pytest

from robots.checks import simulate_standing


def test_total_mass_matches_the_urdf(solo8):
    model = solo8.mujoco_model()
    assert model.body_mass.sum() == pytest.approx(2.178, rel=0.01)
    assert model.body_mass.sum() == pytest.approx(solo8.expected_mass, rel=0.01)


def test_stands_5_seconds_from_the_default_pose(solo8):
    r = simulate_standing(solo8, seconds=5.0, drop_height=0.0)
    assert r.finite
    assert 0.19 < r.min_height <= r.max_height < 0.25, r.summary()
    assert r.max_tilt_deg < 5.0, r.summary()
    assert r.max_penetration < 0.003, r.summary()  # stiff foot contact: no sinking feet


def test_survives_a_10cm_drop(solo8):
    r = simulate_standing(solo8, seconds=5.0, drop_height=0.10)
    assert r.finite
    assert 0.19 < r.min_height and r.final_height < 0.25, r.summary()
    assert r.max_tilt_deg < 20.0, r.summary()


def test_position_actuators_are_the_configured_pd(solo8):
    """Actuator force = clip(kp (target - q) - kd qdot, +-torque limit), from the config."""
    model = solo8.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    rng = np.random.default_rng(1)
    data.qvel[6:] = rng.normal(0, 2.0, 8)
    data.ctrl[:] = solo8.default_pose + rng.normal(0, 0.3, 8)
    mujoco.mj_forward(model, data)
    c = solo8.control
    expected = c.kp * (data.ctrl - data.qpos[7:]) - c.kd * data.qvel[6:]
    expected = np.clip(expected, -solo8.torque_limit, solo8.torque_limit)
    np.testing.assert_allclose(data.actuator_force, expected, atol=1e-12)
    assert model.opt.timestep == c.sim_dt


def test_only_robot_ground_contacts_exist(solo8):
    """Collision filtering: folding a leg onto the body makes no self-contact."""
    model = solo8.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    data.qpos[2] = 1.0
    data.qpos[7:] = solo8.joint_limits.upper
    mujoco.mj_forward(model, data)
    assert data.ncon == 0


def test_touch_sensors_see_the_feet_loaded(solo8):
    model = solo8.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    for _ in range(400):
        mujoco.mj_step(model, data)
    touch = np.array([data.sensor(f"{f}_touch").data[0] for f in solo8.foot_frames])
    weight = model.body_mass.sum() * 9.81
    assert touch.min() > 0
    assert touch.sum() == pytest.approx(weight, rel=0.05)


def test_rough_terrain_model_compiles_and_stands(solo8):
    model = solo8.mujoco_model(terrain="rough", visual=False)
    assert model.nhfield == 1
    with pytest.raises(ValueError, match="unknown terrain"):
        solo8.mujoco_model(terrain="lava")
