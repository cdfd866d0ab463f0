"""Keyframe files -> clips: interpolation, the Pinocchio check, provenance, and one-line errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO

from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.files import InputError
from dataset_tools.keyframes import (
    KeyframeCheckConfig,
    convert_keyframes,
    keyframes_to_clip,
    load_keyframes,
)
from dataset_tools.keyframes.interpolation import periodic_pchip
from dataset_tools.keyframes.synthesis import frame_phases

TROT = REPO / "motions" / "sources" / "trot_forward.toml"
BIPED = REPO / "motions" / "sources" / "biped_walk.toml"


def _edited(tmp_path, source, old, new, name=None):
    text = source.read_text()
    assert old in text, old
    path = tmp_path / (name or source.name)
    path.write_text(text.replace(old, new, 1))
    return path


def test_periodic_pchip_meets_keys_is_periodic_smooth_and_does_not_overshoot():
    phases = np.array([0.1, 0.3, 0.35, 0.8])
    values = np.array([0.0, 1.0, 1.0, -0.5])
    assert periodic_pchip(phases, values, phases) == pytest.approx(values, abs=1e-15)
    assert periodic_pchip(phases, values, np.array([0.05]))[0] == pytest.approx(
        periodic_pchip(phases, values, np.array([1.05]))[0]
    )
    p = np.linspace(0, 1, 20001)
    y = periodic_pchip(phases, values, p)
    assert y.min() >= -0.5 - 1e-12 and y.max() <= 1.0 + 1e-12  # stays within the keys' range
    flat = (p >= 0.3) & (p <= 0.35)
    assert np.all(y[flat] == pytest.approx(1.0))  # equal neighbouring keys: flat, no bump
    slope = np.diff(y) / np.diff(p)
    assert np.abs(np.diff(slope)).max() < 0.05  # C1: no slope jumps at the keys
    assert periodic_pchip(np.array([0.4]), np.array([[2.0, 3.0]]), p[:3]) == pytest.approx(np.tile([2.0, 3.0], (3, 1)))


def _feet_rel_hips(clip, robot):
    """(T, 4, 2) x of each foot relative to its hip along +x, and foot bottom height (Pinocchio,
    base at the playback height: lowest foot on the floor)."""
    from dataset_tools.render.playback import playback_qpos

    model = robot.pinocchio_model()
    data = model.createData()
    feet = [model.getFrameId(f) for f in robot.foot_frames]
    hips = [model.getFrameId(f"{leg}_HFE") for leg in robot.leg_names]
    z = playback_qpos(clip, robot)[:, 2]
    out = np.empty((clip.num_frames, 4, 2))
    for t in range(clip.num_frames):
        pin.framesForwardKinematics(model, data, np.concatenate([[0, 0, z[t]], clip.base_quat_xyzw[t], clip.q[t]]))
        for k in range(4):
            foot, hip = data.oMf[feet[k]].translation, data.oMf[hips[k]].translation
            out[t, k] = [foot[0] - hip[0], foot[2] - robot.foot_radius]
    return out


def test_trot_clip_meets_its_key_poses_and_straight_stance(solo8, tmp_path):
    # A 0.8 s cycle = 40 frames puts frames exactly on the key phases 0, 0.25, 0.5, 0.75.
    path = _edited(tmp_path, TROT, "period_s = 0.6", "period_s = 0.8")
    clip = keyframes_to_clip(path)
    src = load_keyframes(path)
    phase = frame_phases(src)
    feet = _feet_rel_hips(clip, solo8)
    at = {p: np.flatnonzero(np.isclose(phase, p)) for p in (0.0, 0.25, 0.5, 0.75)}
    fl, fr, hl, hr = range(4)
    assert feet[at[0.0]][:, [fl, hr]] == pytest.approx(np.tile([0.045, 0.0], (len(at[0.0]), 2, 1)), abs=1e-8)
    assert feet[at[0.0]][:, [fr, hl]] == pytest.approx(np.tile([-0.045, 0.0], (len(at[0.0]), 2, 1)), abs=1e-8)
    assert feet[at[0.25]][:, [fr, hl]] == pytest.approx(np.tile([0.0, 0.05], (len(at[0.25]), 2, 1)), abs=1e-8)
    # Stance: straight line at constant speed on the floor (0.09 m over half a cycle).
    stance = (phase > 0) & (phase < 0.5)
    expected_x = 0.045 - 0.09 * phase[stance] / 0.5
    assert feet[stance, fl, 0] == pytest.approx(expected_x, abs=1e-8)
    assert np.abs(feet[stance][:, [fl, hr], 1]).max() < 1e-8
    assert feet[~stance, fl, 1].min() >= -1e-9  # the swing never dips into the floor
    # The base height keys (0.23 / 0.235 m) hold where given.
    assert clip.meta["gait"]["base_height_m"] == [0.23, 0.235]
    assert clip.meta["quality"]["base_speed_mps"] == pytest.approx(0.09 / 0.4)
    assert clip.num_frames == 12 * 40 and np.all(np.diff(clip.t_ns) == 20_000_000)
    assert clip.q[0] == pytest.approx(clip.q[40], abs=1e-9)  # one cycle = 40 frames, periodic


def test_convert_writes_the_same_bytes_every_time(tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b" / "b.mcap"
    convert_keyframes(BIPED, a)
    convert_keyframes(BIPED, b)
    assert a.read_bytes() == b.read_bytes()
    clip = load_clip(a)
    assert clip.skill == "biped" and clip.meta["name"] == "biped_walk"
    assert clip.meta["source"]["parameters"] == {"fps": 50.0, "cycles": 12, "period_s": 0.6, "round_decimals": 9}


@pytest.mark.parametrize(
    ("source", "old", "new", "message"),
    [
        (
            TROT,
            "FL = { x = 0.045, h = 0.0 }    # FL",
            "# (FL touchdown key removed)",
            "leg FL needs a key at its touchdown phase 0",
        ),
        (
            TROT,
            "FR = { x = 0.0, h = 0.05 }",
            "FR = { x = 0.0, h = 0.05 }\nFL = { x = 0.01, h = 0.0 }",
            "key at phase 0.25 is in stance but off the straight stance line",
        ),
        (TROT, "HR = { x = 0.045, h = 0.0 }", "HR = { x = 0.06, h = 0.0 }", "_FOOT skates 7.50 mm"),
        (TROT, "FR = { x = 0.0, h = 0.05 }", "FR = { x = 0.35, h = 0.05 }", "leg FR foot target out of reach"),
        (TROT, "FR = { x = 0.0, h = 0.05 }", "FR = { hfe = 0.8, kfe = -1.6 }", "leg FR mixes foot keys and joint keys"),
        (TROT, "FL = [0.0, 0.5]", "FX = [0.0, 0.5]", "unknown leg 'FX'"),
        (TROT, "period_s = 0.6", "period_s = -0.6", "period_s must be positive"),
        (TROT, 'skill = "quadruped"', "skill = 3", "skill must be a non-empty string"),
        (TROT, "[clip]", "[clip\n", "not valid TOML"),
        (BIPED, "HL = { x = -0.026, h = 0.0 }", "HL = { x = -0.08, h = 0.0 }", "HL_HFE = 2.527"),
        (
            BIPED,
            "pitch_deg = -90.0",
            "pitch_deg = -80.0",  # the body leans 10 deg towards its belly: the CoM moves off the feet
            "centre of mass is 32.7 mm outside the support of the stance feet (HL_FOOT, HR_FOOT) at phase 0.0000",
        ),
        (
            TROT,
            "balance_margin_m = 0.04",
            "balance_margin_m = 0.01",
            "centre of mass is 35.9 mm outside the support of the stance feet (FL_FOOT, HR_FOOT)",
        ),
        (TROT, "balance_margin_m = 0.04", "balance_margin_m = -0.01", "balance_margin_m must not be negative"),
        (TROT, "balance_margin_m = 0.04", "margin = 0.04", r"\[check\] has unknown keys \['margin'\]"),
        (
            BIPED,
            "[[pose]]",
            "[[pose]]\nphase = 0.0\nHL = { x = 0.085, h = 0.0 }\n\n[[pose]]",
            "leg HL has two keys at the same phase",
        ),
        (BIPED, "HL = [0.0, 0.55]", "HL = [0.0, 0.55]\nFL = [0.2, 0.3]", "leg FL has a stance phase but joint keys"),
    ],
)
def test_bad_keyframe_files_give_one_line_errors_and_no_output(tmp_path, capsys, source, old, new, message):
    path = _edited(tmp_path, source, old, new)
    out = tmp_path / "out.mcap"
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        keyframes_to_clip(path)
    assert main(["keyframes", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"smsl-dataset: error: {path}: ") and "\n" not in err
    assert not out.exists() and not list(tmp_path.glob(".*partial*"))


def test_keyframes_cli_writes_clip_and_plot(tmp_path, capsys):
    out = tmp_path / "clips" / "trot.mcap"
    assert main(["keyframes", str(TROT), "-o", str(out), "--plot-dir", str(tmp_path / "plots")]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"wrote {out} (360 frames, 7.18 s, quadruped, base speed +0.30 m/s")
    assert out.read_bytes() == (REPO / "motions" / "trot_forward.mcap").read_bytes()
    assert (tmp_path / "plots" / "trot.png").stat().st_size > 10_000
    assert main(["keyframes", str(TROT), str(BIPED), "-o", str(out)]) == 2
    assert "-o takes one FILE, got 2" in capsys.readouterr().err
    assert main(["keyframes", str(tmp_path / "missing.toml"), "-o", str(out)]) == 2
    assert "missing.toml: cannot read" in capsys.readouterr().err


# ---------------------------------------------------------------- static balance


def test_support_distance_of_points_segments_and_polygons():
    from dataset_tools.keyframes import support_distance

    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert support_distance(np.array([0.5, 0.5]), square) == 0.0
    assert support_distance(np.array([1.0, 0.3]), square) == 0.0  # on an edge
    assert support_distance(np.array([2.0, 0.5]), square) == pytest.approx(1.0)
    assert support_distance(np.array([2.0, 2.0]), square[::-1]) == pytest.approx(np.sqrt(2))  # corner, any order
    triangle_with_inner_point = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [0.5, 0.5]])
    assert support_distance(np.array([1.5, 1.5]), triangle_with_inner_point) == pytest.approx(np.sqrt(0.5))
    segment = np.array([[0.0, -0.15], [0.02, 0.15]])  # two feet: the line between them
    assert support_distance(np.array([0.01, 0.0]), segment) == pytest.approx(0.0, abs=1e-15)
    assert support_distance(np.array([0.0, 0.3]), segment) == pytest.approx(np.hypot(0.02, 0.15))  # past an end
    assert support_distance(np.array([0.06, 0.0]), np.array([[0.0, -0.1], [0.0, 0.1]])) == pytest.approx(0.06)
    collinear = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert support_distance(np.array([1.5, 0.2]), collinear) == pytest.approx(0.2)
    assert support_distance(np.array([3.0, 4.0]), np.array([[0.0, 0.0]])) == pytest.approx(5.0)
    assert support_distance(np.array([0.0, 0.0]), np.zeros((0, 2))) == np.inf


def _stand_file(tmp_path, name, *, pitch_deg, height_m, feet, joints=None, check=""):
    """A standing pose (duty 1: the stance feet never lift), one cycle of 10 frames."""
    stance = "\n".join(f"{leg} = [0.0, 1.0]" for leg in feet)
    pose = [f"{leg} = {{ x = {x}, h = 0.0 }}" for leg, x in feet.items()]
    pose += [f"{leg} = {{ hfe = {a}, kfe = {b} }}" for leg, (a, b) in (joints or {}).items()]
    path = tmp_path / f"{name}.toml"
    path.write_text(
        f'[clip]\nname = "{name}"\nrobot = "solo8"\nskill = "biped"\nlicence = "CC-BY-4.0"\nfps = 50.0\ncycles = 1\n\n'
        f"[gait]\nperiod_s = 0.2\n[gait.stance]\n{stance}\n\n{check}\n"
        f"[base]\nheight_m = {height_m}\npitch_deg = {pitch_deg}\n\n[[pose]]\nphase = 0.0\n" + "\n".join(pose) + "\n"
    )
    return path


def _mujoco_com_xy(clip, robot):
    """(T, 2) m: the whole robot's centre of mass over the ground by MuJoCo (an independent
    engine), base above the origin at the clip's playback height."""
    import mujoco

    from dataset_tools.render.playback import playback_qpos

    model = robot.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    out = []
    for qpos in playback_qpos(clip, robot, model):
        data.qpos[:] = qpos
        data.qpos[:2] = 0.0
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        out.append(data.subtree_com[model.body(robot.base_link).id, :2].copy())
    return np.array(out)


FOLDED = {"FL": (0.8, -1.6), "FR": (0.8, -1.6)}  # front legs held out in front of the vertical body


def test_balance_of_standing_poses_with_known_answers(tmp_path, solo8):
    # Four feet straight under the hips of a level body: the CoM (near the middle) is inside the
    # rectangle of the feet, distance 0.
    four = _stand_file(
        tmp_path, "four", pitch_deg=0.0, height_m=0.23, feet={leg: 0.0 for leg in ("FL", "FR", "HL", "HR")}
    )
    balance = keyframes_to_clip(four).meta["quality"]["balance"]
    assert balance["max_double_support_m"] == 0.0 and balance["max_single_support_m"] is None
    assert balance["margin_m"] == 0.005  # KeyframeCheckConfig's default

    # Vertical body on the hind feet: the support is the line between them (y = +-0.15 m at the
    # feet's x), so the distance is |CoM x - feet x|. Feet under the CoM (6 mm towards the belly
    # from the hips) pass; 4 cm further towards the belly they fail.
    upright = _stand_file(
        tmp_path, "upright", pitch_deg=-90.0, height_m=0.45, feet={"HL": 0.006, "HR": 0.006}, joints=FOLDED
    )
    clip = keyframes_to_clip(upright)
    com = _mujoco_com_xy(clip, solo8)
    feet_x = 0.006  # the hips sit straight above the base origin of a vertical body (hip z offset 0)
    assert np.abs(com[:, 1]).max() < 1e-9  # a symmetric robot: the CoM is in its middle plane
    expected = np.abs(com[:, 0] - feet_x)
    reported = np.array(clip.meta["quality"]["balance"]["com_support_distance_m"])
    assert reported == pytest.approx(expected, abs=2e-6)  # Pinocchio's figure against MuJoCo's CoM
    assert expected.max() < 0.001

    leaning = _stand_file(
        tmp_path, "leaning", pitch_deg=-90.0, height_m=0.45, feet={"HL": 0.046, "HR": 0.046}, joints=FOLDED
    )
    loose = keyframes_to_clip(leaning, KeyframeCheckConfig(balance_margin=0.05))
    expected = np.abs(_mujoco_com_xy(loose, solo8)[:, 0] - 0.046)
    assert loose.meta["quality"]["balance"]["max_double_support_m"] == pytest.approx(expected.max(), abs=2e-6)
    assert 0.03 < expected.max() < 0.04  # the legs reaching out pull the CoM 3 mm along
    with pytest.raises(InputError, match=f"centre of mass is {expected[0] * 1000:.1f} mm outside the support of the"):
        keyframes_to_clip(leaning)
    assert loose.meta["quality"]["balance"]["margin_m"] == 0.05
    # A file's [check] margin replaces the config's.
    lenient = _stand_file(
        tmp_path,
        "lenient",
        pitch_deg=-90.0,
        height_m=0.45,
        feet={"HL": 0.046, "HR": 0.046},
        joints=FOLDED,
        check="[check]\nbalance_margin_m = 0.05\n",
    )
    assert keyframes_to_clip(lenient).meta["quality"]["balance"]["margin_m"] == 0.05

    # A level body on its hind feet alone: the CoM is ~0.2 m ahead of them.
    rearing = _stand_file(tmp_path, "rearing", pitch_deg=0.0, height_m=0.25, feet={"HL": 0.0, "HR": 0.0}, joints=FOLDED)
    with pytest.raises(InputError, match=r"centre of mass is 1\d\d\.\d mm outside"):
        keyframes_to_clip(rearing)
    clip = keyframes_to_clip(rearing, KeyframeCheckConfig(balance_margin=1.0))
    hind_x = -0.19  # the hind hips' x in the base frame (the URDF's joint placement)
    expected = np.abs(_mujoco_com_xy(clip, solo8)[:, 0] - hind_x)
    assert clip.meta["quality"]["balance"]["com_support_distance_m"] == pytest.approx(expected, abs=2e-6)
    assert main(["keyframes", str(rearing), "-o", str(tmp_path / "rearing.mcap")]) == 2
    assert not (tmp_path / "rearing.mcap").exists()
