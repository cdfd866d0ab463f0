"""smsl-dataset convert: the options are grouped by input kind in --help, and an option given for
an input kind it does not apply to is refused (one line, exit 2, nothing written)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from log_fixtures import SOLO8, q_true, write_csv

from dataset_tools.cli import build_parser, main
from dataset_tools.verbs import convert

REPO = Path(__file__).resolve().parents[2]
KEYFRAMES = REPO / "motions" / "sources" / "trot_forward.toml"


def _convert_parser():
    parser = build_parser()
    return next(a for a in parser._subparsers._group_actions if a.dest == "verb").choices["convert"]


def test_help_groups_every_option_by_the_kinds_it_applies_to():
    p = _convert_parser()
    options = [a for a in p._actions if a.option_strings and a.dest != "help"]
    assert len(options) == 30
    assert all(a.help for a in options)
    grouped = {a.dest for g in p._action_groups for a in g._group_actions if "[" in (g.title or "")}
    # every option but -o/--output, --format and --no-link-tf (which apply to every kind) names its kinds
    assert grouped == {a.dest for a in options} - {"output", "format", "no_link_tf"}
    kinds = {k for _, ks in convert.APPLIES_TO.values() for k in ks}
    assert kinds <= set(convert.KINDS) and "keyframes" not in kinds
    text = p.format_help()
    assert "ROS 2 bags [rosbag]:" in text and "2D keypoints (monocular fit) [keypoints2d]:" in text


@pytest.mark.parametrize("make, options, refused", [
    ("keyframes", ["--robot", "solo8"], "--robot"),
    ("keyframes", ["--rate", "25", "--force"], "--rate, --force"),
    ("csv", ["--camera", "cal.toml", "--topic", "/joint_states"], "--topic, --camera"),
    ("csv", ["--ik", "analytic"], "--ik"),
    ("points", ["--lowpass", "5"], "--lowpass"),
    ("points", ["--time-column", "t"], "--time-column"),
])
def test_an_option_that_does_not_apply_to_the_input_kind_is_refused(tmp_path, capsys, make, options, refused):
    if make == "keyframes":
        source = KEYFRAMES
    elif make == "csv":
        t = np.arange(0, 2.0, 0.01)
        source = write_csv(tmp_path / "log.csv", t, SOLO8, q_true(t))
    else:
        source = tmp_path / "pts.csv"
        source.write_text("time,FL_foot_x,FL_foot_y,FL_foot_z\n0,0,0,0\n0.01,0,0,0\n")
    out = tmp_path / "out"
    assert main(["convert", str(source), "-o", str(out), *options]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("smsl-dataset: error:") and str(source) in err
    assert f"{refused} do" in err and "not apply to a" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [source.name] if source.parent == tmp_path else [])


def test_options_that_apply_are_accepted_and_defaults_fill_the_rest(tmp_path, capsys):
    t = np.arange(0, 3.0, 0.01)
    csv = write_csv(tmp_path / "log.csv", t, SOLO8, q_true(t))
    assert main(["convert", str(csv), "-o", str(tmp_path / "c.mcap"), "--time-column", "time", "--no-trim",
                 "--rate", "25"]) == 0, capsys.readouterr().err
    from dataset_tools import load_clip

    clip = load_clip(tmp_path / "c.mcap")
    assert clip.fps == pytest.approx(25.0)
    # keyframes take no option but -o and --format
    assert main(["convert", str(KEYFRAMES), "-o", str(tmp_path / "kf.mcap"), "--format", "keyframes"]) == 0
    assert load_clip(tmp_path / "kf.mcap").skill is not None
