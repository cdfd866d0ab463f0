"""Per-link transforms of a clip for /tf: the URDF's link tree posed by Pinocchio forward kinematics.

Each URDF joint gives one edge parent link -> child link (names as in the URDF), the edges that
robot_state_publisher would publish, so a viewer with the URDF (Foxglove's 3D panel) shows the
legs move without ROS. The pose of the child in the parent's frame comes from Pinocchio's
forward kinematics of the joint positions (the base pose does not enter: the edges are relative
to base_link, whose own pose is the clip's odom -> base_link transform).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from dataset_tools.rotations import matrix_to_quat_vectorised


def urdf_link_edges(urdf_text: str) -> tuple[tuple[str, str], ...]:
    """(parent link, child link) for every joint of the URDF, parents before their children."""
    root = ET.fromstring(urdf_text)
    edges = [(j.find("parent").get("link"), j.find("child").get("link")) for j in root.iter("joint")]
    children = {c for _, c in edges}
    placed = {p for p, _ in edges if p not in children}  # the root link(s)
    ordered = []
    while len(ordered) < len(edges):
        step = [e for e in edges if e[0] in placed and e not in ordered]
        if not step:
            raise ValueError("URDF joints do not form a tree")
        ordered += step
        placed |= {c for _, c in step}
    return tuple(ordered)


@dataclass(frozen=True)
class LinkTransforms:
    """edges: (parent, child) link names; translation: (T, E, 3) m; quat_xyzw: (T, E, 4):
    the child link's pose in its parent's frame at every frame."""

    edges: tuple[tuple[str, str], ...]
    translation: np.ndarray
    quat_xyzw: np.ndarray


@dataclass(frozen=True)
class _Joint:
    parent: str
    child: str
    name: str
    kind: str  # URDF joint type
    axis: np.ndarray  # (3,) unit, in the joint frame


def _urdf_joints(urdf_text: str) -> list[_Joint]:
    root = ET.fromstring(urdf_text)
    by_child = {}
    for j in root.iter("joint"):
        axis_el = j.find("axis")
        axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
        by_child[j.find("child").get("link")] = _Joint(
            j.find("parent").get("link"), j.find("child").get("link"), j.get("name"), j.get("type"),
            axis / np.linalg.norm(axis))
    return [by_child[c] for _, c in urdf_link_edges(urdf_text)]


def link_transforms(model, urdf_text: str, q: np.ndarray, joint_names: tuple[str, ...] | list[str]) -> LinkTransforms:
    """Every URDF edge's pose for the joint positions q (T, n), columns in ``joint_names`` order.

    The placement of each edge's joint (its URDF origin) is the child link in the parent link's
    frame from Pinocchio's forward kinematics at the zero configuration of the free-flyer model;
    a frame's pose is that placement moved by its joint's position about (revolute, continuous)
    or along (prismatic) the joint's axis, as the URDF defines a joint and Pinocchio applies it,
    computed for all frames at once. ``tests/dataset_tools/clips/test_link_tf.py`` checks the result
    against Pinocchio's forward kinematics frame by frame.
    """
    import pinocchio as pin

    joints = _urdf_joints(urdf_text)
    links = sorted({name for j in joints for name in (j.parent, j.child)})
    missing = [name for name in links if not model.existFrame(name)]
    if missing:
        raise ValueError(f"URDF links without a Pinocchio frame: {missing}")
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    # Neutral has the joints at 0 (revolute, prismatic) and the base at the origin.
    q = np.asarray(q, dtype=float)
    T = q.shape[0]
    trans = np.empty((T, len(joints), 3))
    rot = np.empty((T, len(joints), 3, 3))
    column = {name: i for i, name in enumerate(joint_names)}
    for e, j in enumerate(joints):
        origin = data.oMf[model.getFrameId(j.parent)].actInv(data.oMf[model.getFrameId(j.child)])
        o_rot, o_trans = np.array(origin.rotation), np.array(origin.translation)
        if j.kind == "fixed":
            rot[:, e], trans[:, e] = o_rot, o_trans
            continue
        if j.name not in column:
            raise ValueError(f"URDF joint '{j.name}' ({j.kind}) is not one of the clip's joints {list(joint_names)}")
        x = q[:, column[j.name]]
        if j.kind in ("revolute", "continuous"):
            k = np.array([[0, -j.axis[2], j.axis[1]], [j.axis[2], 0, -j.axis[0]], [-j.axis[1], j.axis[0], 0]])
            r = np.eye(3) + np.sin(x)[:, None, None] * k + (1 - np.cos(x))[:, None, None] * (k @ k)
            rot[:, e], trans[:, e] = o_rot @ r, o_trans
        elif j.kind == "prismatic":
            rot[:, e], trans[:, e] = o_rot, o_trans + (x[:, None] * j.axis) @ o_rot.T
        else:
            raise ValueError(f"URDF joint '{j.name}' of type {j.kind}: per-link TF supports fixed, revolute, "
                             "continuous and prismatic joints")
    return LinkTransforms(tuple((j.parent, j.child) for j in joints), trans, matrix_to_quat_vectorised(rot))
