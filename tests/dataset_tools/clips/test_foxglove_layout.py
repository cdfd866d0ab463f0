"""The Foxglove layout in motions/ refers to what a clip file carries."""

from __future__ import annotations

import json
import re

from clip_fixtures import trot_clip
from conftest import REPO
from mcap.reader import make_reader

import robots
from dataset_tools import save_clip

LAYOUT = REPO / "motions" / "solo8_clip.foxglove-layout.json"


def _panels(node):
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def test_layout_panels_topics_and_joint_labels_match_a_clip(tmp_path):
    layout = json.loads(LAYOUT.read_text())
    panels = _panels(layout["layout"])
    assert sorted(panels) == sorted(layout["configById"])
    path = tmp_path / "c.mcap"
    save_clip(trot_clip(20), path)
    with open(path, "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    three_d = layout["configById"]["3D!smsl-clip"]
    (urdf,) = [layer for layer in three_d["layers"].values() if layer["layerId"] == "foxglove.Urdf"]
    assert urdf["sourceType"] == "topic" and urdf["topic"] in topics
    assert three_d["followTf"] == robots.load("solo8").base_link
    names = robots.load("solo8").joint_names
    joints = layout["configById"]["Plot!smsl-joints"]["paths"]
    for i, p in enumerate(joints):
        assert p["value"] == f"/joint_states.position[{i}]" and p["label"] == names[i]
    for panel in layout["configById"].values():
        for p in panel.get("paths", []):
            assert re.match(r"^(/[a-z_]+)", p["value"]).group(1) in topics


def test_layout_frames_are_the_frames_a_clip_carries_on_tf(tmp_path):
    """The URDF layer draws each link at its TF frame: the clip's per-link TF are those frames."""
    from dataset_tools.clips import cdr

    layout = json.loads(LAYOUT.read_text())
    frames = {k.removeprefix("frame:") for k in layout["configById"]["3D!smsl-clip"]["transforms"]}
    path = tmp_path / "c.mcap"
    save_clip(trot_clip(5), path)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        (tf_channel,) = [c.id for c in reader.get_summary().channels.values() if c.topic == "/tf"]
        _, _, msg = next(m for m in reader.iter_messages() if m[1].id == tf_channel)
    transforms, _ = cdr.decode_tf_message(msg.data)
    on_tf = {t.parent for t in transforms} | {t.child for t in transforms}
    assert frames == on_tf, (frames ^ on_tf)
