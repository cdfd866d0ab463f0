"""MuJoCo and Pinocchio must describe the same robot: same joint order, same foot positions."""

import mujoco
import numpy as np
import pinocchio as pin


def random_configurations(solo8, n, rng):
    """n random (position, unit quaternion wxyz, joints within the training limits)."""
    pos = rng.uniform(-2.0, 2.0, (n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    lim = solo8.joint_limits
    q = rng.uniform(lim.lower, lim.upper, (n, solo8.num_joints))
    return pos, quat, q


def test_joint_order_is_the_same_in_both(solo8):
    model = solo8.mujoco_model()
    mj_joints = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    pin_joints = list(solo8.pinocchio_model().names[2:])
    actuators = [model.actuator(i).name for i in range(model.nu)]
    assert mj_joints == pin_joints == actuators == list(solo8.joint_names)
    # actuator i drives joint qpos[7 + i]
    assert [model.jnt_qposadr[model.actuator_trnid[i, 0]] for i in range(model.nu)] == list(range(7, 15))


def test_foot_positions_agree_on_1000_random_configurations(solo8):
    rng = np.random.default_rng(0)
    model = solo8.mujoco_model()
    data = mujoco.MjData(model)
    pmodel = solo8.pinocchio_model()
    pdata = pmodel.createData()
    frame_ids = [pmodel.getFrameId(f) for f in solo8.foot_frames]
    body_ids = [model.body(f).id for f in solo8.foot_frames]
    pos, quat_wxyz, q = random_configurations(solo8, 1000, rng)
    worst = 0.0
    for k in range(1000):
        data.qpos[:3], data.qpos[3:7], data.qpos[7:] = pos[k], quat_wxyz[k], q[k]
        mujoco.mj_kinematics(model, data)
        q_pin = np.concatenate([pos[k], quat_wxyz[k, [1, 2, 3, 0]], q[k]])  # Pinocchio: x y z w
        pin.framesForwardKinematics(pmodel, pdata, q_pin)
        p_pin = np.array([pdata.oMf[i].translation for i in frame_ids])
        worst = max(worst, np.abs(data.xpos[body_ids] - p_pin).max())
    assert worst < 1e-9, f"foot positions differ by {worst:.3e} m"


def test_foot_sites_sit_at_the_foot_frames(solo8):
    model = solo8.mujoco_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_kinematics(model, data)
    for foot in solo8.foot_frames:
        np.testing.assert_allclose(data.site(foot).xpos, data.body(foot).xpos, atol=1e-12)
