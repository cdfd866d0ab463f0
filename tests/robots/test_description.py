"""Loading robot descriptions: the facts, the cache, and one-line errors for broken descriptions."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

import robots
from robots import RobotDescriptionError


def test_solo8_facts(solo8):
    assert solo8.joint_names == ("FL_HFE", "FL_KFE", "FR_HFE", "FR_KFE", "HL_HFE", "HL_KFE", "HR_HFE", "HR_KFE")
    assert solo8.foot_frames == ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")
    assert solo8.urdf_path.name == "solo.urdf" and solo8.urdf_path.is_file()
    assert "site-packages" in str(solo8.urdf_path) or "dist-packages" in str(solo8.urdf_path)
    # hind HFE must reach about +-pi/2 for the bipedal stance, in training and in clips
    assert solo8.joint_limits.upper[4] > np.pi / 2 and solo8.validation_limits.lower[6] < -np.pi / 2
    assert np.all(solo8.joint_limits.contains(solo8.default_pose))
    assert solo8.control.policy_dt == pytest.approx(0.02)
    assert robots.available() == ["solo8"]


def test_compiled_model_is_cached_and_identical(solo8, tmp_path, monkeypatch):
    monkeypatch.setenv("SMSL_CACHE_DIR", str(tmp_path))
    first = solo8.mujoco_model()
    files = list((tmp_path / "mujoco").glob("*.mjb"))
    assert len(files) == 1
    second = solo8.mujoco_model()
    assert second.nbody == first.nbody and np.array_equal(second.geom_size, first.geom_size)
    files[0].write_bytes(b"garbage")  # a damaged cache entry is rebuilt
    assert solo8.mujoco_model().nbody == first.nbody
    solo8.mujoco_model(visual=False)
    assert len(list((tmp_path / "mujoco").glob("*.mjb"))) == 2


def test_failed_cache_write_leaves_no_temporary(solo8, tmp_path, monkeypatch):
    monkeypatch.setenv("SMSL_CACHE_DIR", str(tmp_path))

    def fail(model, filename, buffer):
        with open(filename, "wb") as fh:  # half a file, then the error
            fh.write(b"half")
        raise ValueError("disk full")

    monkeypatch.setattr(mujoco, "mj_saveModel", fail)
    model = solo8.mujoco_model()  # the compiled model is still returned
    assert model.nu == 8
    assert list((tmp_path / "mujoco").iterdir()) == []


def _broken(tmp_path, solo8, old, new):
    text = solo8.description_file.read_text()
    assert old in text
    path = tmp_path / "broken.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('package = "example-robot-data"', 'package = "no-such-robot-data"', "'no-such-robot-data' is not installed"),
        ('path = "robots/solo_description/robots/solo.urdf"', 'path = "robots/nope.urdf"', "URDF missing"),
        ("kd = 0.1 ", "# kd removed ", "missing key 'control.kd'"),
        ('KFE = [-2.8, 2.8]', 'KNEE = [-2.8, 2.8]', "missing key 'limits.training.KFE'"),
        ('name = "solo8"', 'name = "solo8', "not valid TOML"),
        ("default_pose = [0.8, -1.6, 0.8, -1.6, 0.8, -1.6, 0.8, -1.6]", "default_pose = [0.8]", "has 1 values for 8 joints"),
    ],
)
def test_broken_description_gives_a_clear_error(tmp_path, solo8, old, new, message):
    with pytest.raises(RobotDescriptionError, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        robots.load("solo8", _broken(tmp_path, solo8, old, new))


def test_wrong_joint_names_are_caught_by_both_models(tmp_path, solo8):
    spec = robots.load("solo8", _broken(tmp_path, solo8, '"FL_HFE", "FL_KFE"', '"FLX_HFE", "FL_KFE"'))
    with pytest.raises(RobotDescriptionError, match="joint order"):
        spec.pinocchio_model()
    with pytest.raises(RobotDescriptionError, match="no joint 'FLX_HFE'"):
        spec.mujoco_model()


def test_unknown_robot():
    with pytest.raises(RobotDescriptionError, match="no description for robot 'spot'.*known: solo8"):
        robots.load("spot")


def test_cli_reports_a_missing_robot_in_one_line():
    proc = subprocess.run([sys.executable, "-m", "dataset_tools.cli", "robot", "spot"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "no description for robot 'spot'" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_prints_the_robot(solo8):
    proc = subprocess.run([sys.executable, "-m", "dataset_tools.cli", "robot"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for name in solo8.joint_names:
        assert name in proc.stdout
    assert solo8.urdf_sha256 in proc.stdout


def test_mujoco_model_has_the_sensors_and_keyframe(solo8):
    model = solo8.mujoco_model()
    names = {model.sensor(i).name for i in range(model.nsensor)}
    assert {"imu_quat", "imu_gyro", "imu_acc", "imu_linvel"} <= names
    assert {f"{f}_touch" for f in solo8.foot_frames} <= names
    assert model.key("stand").qpos[2] == pytest.approx(solo8.standing_height)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
