"""Ground-truth render rig: MuJoCo offscreen scenes seen by cameras with known intrinsics and poses.

Two scenes, both rendered with ``mujoco.Renderer`` (``MUJOCO_GL=egl`` renders on the CPU):

- ``BoardScene``: a calibration board (checkerboard or ChArUco texture) at known poses, for
  calibration tests.
- ``MarkerRobotScene``: the robot (from ``robots.load(name)``) with ArUco markers on small plates
  fixed to its bodies, moved kinematically through a known joint trajectory; returns the frames
  and the true 3D position of every marker centre.

Cameras are ``CameraModel`` objects (zero distortion): the rig turns K and the pose into a MuJoCo
camera with the same pinhole model. Markers and boards are textured thin slabs whose texture
coordinates are set explicitly, so that every printed corner lies at a known 3D point.
Later issues reuse this rig (monocular fits, end-to-end video -> clip checks).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataset_tools.files import write_atomic
from dataset_tools.rotations import matrix_to_quat
from dataset_tools.vision.boards import Board, aruco_dictionary
from dataset_tools.vision.cameras import CameraModel

os.environ.setdefault("MUJOCO_GL", "egl")

# MuJoCo cameras look along their -z with y up; OpenCV cameras along +z with y down.
_CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])
_HIDDEN_GROUP = 5  # geom/site group that the renderer does not draw (truth sites)


def look_at(
    name: str,
    eye: Sequence[float],
    target: Sequence[float],
    size: tuple[int, int] = (640, 480),
    focal: float | tuple[float, float] = 600.0,
    principal: tuple[float, float] | None = None,
    up: Sequence[float] = (0.0, 0.0, 1.0),
) -> CameraModel:
    """A distortion-free camera at ``eye`` (m, world) looking at ``target``, world ``up`` on top.

    focal: px (fx = fy, or (fx, fy)); principal: (cx, cy) px, default the image centre
    ((w - 1) / 2, (h - 1) / 2 in OpenCV's pixel convention).
    """
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r_cw = np.stack([x, y, z])  # rows: camera axes in world -> world-to-camera rotation
    fx, fy = (focal, focal) if np.isscalar(focal) else focal
    w, h = size
    cx, cy = principal if principal is not None else ((w - 1) / 2, (h - 1) / 2)
    k = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    return CameraModel(name, size, k).with_pose(r_cw, -r_cw @ eye)


# The demo rig that the vision tests and bench_video_pipeline render: four cameras around a Solo8
# at the origin, two per side, with known and slightly different intrinsics (so that calibration
# has to tell them apart).
DEMO_TARGET = (-0.05, 0.0, 0.18)  # the point every demo camera looks at (the Solo8's body), m


def demo_cameras() -> list[CameraModel]:
    return [
        look_at("left_front", [0.35, 0.75, 0.55], DEMO_TARGET, focal=(610.0, 600.0), principal=(326.0, 236.0)),
        look_at("left_rear", [-0.45, 0.70, 0.55], DEMO_TARGET, focal=590.0, principal=(316.0, 244.0)),
        look_at("right_front", [0.35, -0.75, 0.55], DEMO_TARGET),
        look_at("right_rear", [-0.45, -0.70, 0.55], DEMO_TARGET, focal=(605.0, 603.0)),
    ]


def _quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """MuJoCo's w x y z quaternion of a 3 x 3 rotation."""
    x, y, z, w = matrix_to_quat(np.asarray(rot, dtype=float)[None])[0]
    return np.array([w, x, y, z])


def add_camera(spec, cam: CameraModel) -> None:
    """Add a MuJoCo camera to ``spec`` with the pinhole model of ``cam`` (distortion ignored).

    MuJoCo's intrinsic camera: focal and principal in pixels with a nominal sensor; its principal
    point is an offset from the image centre, positive to the left and up (measured against
    OpenCV's convention by the rig's tests).
    """
    w, h = cam.size
    r_wc_mj = cam.rotation.T @ _CV_FROM_MJ  # MuJoCo camera axes in the world
    mjcam = spec.worldbody.add_camera(name=cam.name, pos=cam.centre, quat=_quat_wxyz(r_wc_mj))
    pitch = 1e-5  # m per pixel of the nominal sensor (any value: only ratios matter)
    mjcam.resolution = [w, h]
    mjcam.sensor_size = [w * pitch, h * pitch]
    mjcam.focal_pixel = [cam.fx, cam.fy]
    mjcam.principal_pixel = [(w / 2 - 0.5) - cam.cx, (h / 2 - 0.5) - cam.cy]


def _textured_slab(spec, name: str, image: np.ndarray, half: tuple[float, float], thickness: float = 0.002):
    """Mesh + material for a thin slab whose +z face shows ``image`` (H, W) or (H, W, 3) uint8.

    The slab's frame: centred, image row 0 along +y, column 0 along -x; the back faces use the
    image's top-left texel.
    """
    import mujoco

    rgb = image if image.ndim == 3 else np.repeat(image[:, :, None], 3, axis=2)
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    tex = spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, width=rgb.shape[1], height=rgb.shape[0], nchannel=3)
    tex.data = rgb.tobytes()
    mat = spec.add_material(name=name, specular=0.0, shininess=0.0, reflectance=0.0, emission=0.4)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
    ex, ey = half
    t = thickness
    mesh = spec.add_mesh(name=name)
    mesh.uservert = [-ex, -ey, 0, ex, -ey, 0, ex, ey, 0, -ex, ey, 0, -ex, -ey, -t, ex, -ey, -t, ex, ey, -t, -ex, ey, -t]
    corner = 0.5 / max(rgb.shape[:2])  # a texel of the white margin
    mesh.usertexcoord = [0, 1, 1, 1, 1, 0, 0, 0, corner, corner]
    sides = [4, 6, 5, 4, 7, 6, 0, 4, 5, 0, 5, 1, 1, 5, 6, 1, 6, 2, 2, 6, 7, 2, 7, 3, 3, 7, 4, 3, 4, 0]
    mesh.userface = [0, 1, 2, 0, 2, 3, *sides]
    mesh.userfacetexcoord = [0, 1, 2, 0, 2, 3, *([4] * len(sides))]
    return name


def _setup_visual(spec, size: tuple[int, int], supersample: int = 1) -> None:
    spec.visual.global_.offwidth = max(int(size[0]) * supersample, spec.visual.global_.offwidth)
    spec.visual.global_.offheight = max(int(size[1]) * supersample, spec.visual.global_.offheight)
    spec.visual.headlight.ambient = [0.5, 0.5, 0.5]
    spec.visual.headlight.diffuse = [0.4, 0.4, 0.4]
    spec.visual.quality.shadowsize = 0


def _max_size(cameras: Sequence[CameraModel]) -> tuple[int, int]:
    return max(c.size[0] for c in cameras), max(c.size[1] for c in cameras)


def _supersampled(cam: CameraModel, factor: int) -> CameraModel:
    """The camera rendering ``factor`` x the pixels, so that ``factor`` x ``factor`` block means
    give ``cam``'s image (pixel centres: x_hi = factor x + (factor - 1) / 2)."""
    k = cam.matrix.copy()
    k[:2, :2] *= factor
    k[:2, 2] = factor * k[:2, 2] + (factor - 1) / 2
    return CameraModel(cam.name, (cam.size[0] * factor, cam.size[1] * factor), k, rvec=cam.rvec, tvec=cam.tvec)


class _Renderers:
    """One mujoco.Renderer per image size, closed together; renders ``supersample`` x larger and
    averages pixel blocks (anti-aliasing that keeps the pinhole model exact)."""

    def __init__(self, model, supersample: int = 1):
        self.model = model
        self.supersample = int(supersample)
        self._by_size = {}

    def render(self, data, cam: CameraModel) -> np.ndarray:
        import mujoco

        s = self.supersample
        w, h = cam.size[0] * s, cam.size[1] * s
        if (w, h) not in self._by_size:
            self._by_size[(w, h)] = mujoco.Renderer(self.model, height=h, width=w)
        r = self._by_size[(w, h)]
        r.update_scene(data, camera=cam.name)
        img = r.render()
        if s == 1:
            return img
        import cv2

        return cv2.resize(img, cam.size, interpolation=cv2.INTER_AREA)  # exact s x s block means

    def close(self) -> None:
        for r in self._by_size.values():
            r.close()
        self._by_size.clear()


class BoardScene:
    """A calibration board as a mocap body, seen by ``cameras``; poses given board -> world.

    Board frame as in ``boards.Board``: origin at the first inner corner, z into the board.
    """

    def __init__(self, cameras: Sequence[CameraModel], board: Board, px_per_square: int = 64, supersample: int = 1):
        import mujoco

        self.cameras = tuple(cameras)
        self.board = board
        image, margin = board.image(px_per_square)
        h_img, w_img = image.shape
        metres_per_px = board.square / px_per_square
        half = (w_img * metres_per_px / 2, h_img * metres_per_px / 2)
        # Inner corner 0 in the slab frame (slab x = board x, slab y = -board y, slab z = -board z).
        self._origin_in_slab = np.array(
            [-half[0] + (margin + px_per_square) * metres_per_px, half[1] - (margin + px_per_square) * metres_per_px, 0.0]
        )
        spec = mujoco.MjSpec()
        spec.modelname = "board_scene"
        _setup_visual(spec, _max_size(self.cameras), supersample)
        _textured_slab(spec, "board", image, half)
        body = spec.worldbody.add_body(name="board", mocap=True)
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="board", material="board", contype=0, conaffinity=0)
        spec.worldbody.add_light(name="top", pos=[0, 0, 3], dir=[0, 0, -1], diffuse=[0.3, 0.3, 0.3], castshadow=False)
        for cam in self.cameras:
            add_camera(spec, _supersampled(cam, supersample))
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._renderers = _Renderers(self.model, supersample)

    def corners_world(self, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
        """(N, 3) true inner-corner positions for a board pose (rot (3, 3), trans (3,) board -> world)."""
        return self.board.object_points() @ np.asarray(rot).T + np.asarray(trans)

    def render(self, poses: Sequence[tuple[np.ndarray, np.ndarray]], progress: bool = False) -> dict[str, list[np.ndarray]]:
        """Images (H, W, 3) uint8 RGB per camera name, one per board pose (rot, trans)."""
        import mujoco
        from tqdm import tqdm

        flip = np.diag([1.0, -1.0, -1.0])  # slab frame <-> board frame (its own inverse)
        out = {c.name: [] for c in self.cameras}
        for rot, trans in tqdm(poses, desc="render board", disable=not progress, file=None):
            r_ws = np.asarray(rot) @ flip
            self.data.mocap_pos[0] = np.asarray(trans) - r_ws @ self._origin_in_slab
            self.data.mocap_quat[0] = _quat_wxyz(r_ws)
            mujoco.mj_forward(self.model, self.data)
            for cam in self.cameras:
                out[cam.name].append(self._renderers.render(self.data, cam))
        return out

    def close(self) -> None:
        self._renderers.close()


def board_pose_facing(center: Sequence[float], normal: Sequence[float], spin_deg: float, board: Board) -> tuple[np.ndarray, np.ndarray]:
    """A board pose (rot, trans, board -> world) whose printed face points along ``normal`` and whose
    centre sits at ``center``; ``spin_deg`` turns it about its normal."""
    n = np.asarray(normal, dtype=float)
    n /= np.linalg.norm(n)
    z = -n  # board z points into the board, away from the viewer
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    a = np.radians(spin_deg)
    x, y = np.cos(a) * x + np.sin(a) * y, -np.sin(a) * x + np.cos(a) * y
    rot = np.stack([x, y, z], axis=1)
    cols, rows = board.inner
    mid = np.array([(cols - 1) * board.square / 2, (rows - 1) * board.square / 2, 0.0])
    return rot, np.asarray(center, dtype=float) - rot @ mid


def calibration_poses(cameras: Sequence[CameraModel], board: Board, per_camera: int = 10, shared: int = 6,
                      seed: int = 0, fill: float = 0.45, max_tilt_deg: float = 40.0,
                      target: Sequence[float] = (0.0, 0.0, 0.2), shared_at: Sequence[float] | None = None
                      ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Board poses (rot, trans, board -> world) for a calibration capture, as a person would hold it.

    For each camera, ``per_camera`` poses spread over its image (a 3 x 3 grid of directions
    plus jitter), the board ``fill`` of the image width wide and tilted up to ``max_tilt_deg`` about
    random in-plane axes; then ``shared`` poses near ``shared_at`` (default ``target``) facing the cameras' mean direction,
    tilted by up to a third of ``max_tilt_deg``, which all cameras see (for the extrinsics).
    """
    rng = np.random.default_rng(seed)
    cols, rows = board.inner
    width = (cols + 1) * board.square
    poses = []

    def tilted(normal: np.ndarray, scale: float = 1.0) -> np.ndarray:
        axis = np.cross(normal, rng.normal(size=3))
        axis /= np.linalg.norm(axis)
        a = np.radians(rng.uniform(0.4, 1.0) * max_tilt_deg * scale)
        n = normal * np.cos(a) + np.cross(axis, normal) * np.sin(a) + axis * (axis @ normal) * (1 - np.cos(a))
        return n / np.linalg.norm(n)

    def in_view(cam: CameraModel, pose) -> bool:
        rot, trans = pose
        corners = np.array([[-1, -1, 0], [cols, -1, 0], [cols, rows, 0], [-1, rows, 0]], float) * board.square
        pts = corners @ rot.T + trans
        if np.any((pts @ cam.rotation.T + cam.tvec)[:, 2] <= 0.05):
            return False
        px = cam.project(pts)
        w, h = cam.size
        return bool(np.all((px > 2) & (px < np.array([w - 3, h - 3]))))

    for cam in cameras:
        w, h = cam.size
        dist = cam.fx * width / (fill * w)
        grid = [(u, v) for u in (0.3, 0.5, 0.7) for v in (0.3, 0.5, 0.7)]
        i = tries = 0
        while i < per_camera and tries < 50 * per_camera:
            tries += 1
            u, v = grid[i % len(grid)]
            px = np.array([(u + rng.uniform(-0.05, 0.05)) * w, (v + rng.uniform(-0.05, 0.05)) * h])
            ray_cam = np.array([(px[0] - cam.cx) / cam.fx, (px[1] - cam.cy) / cam.fy, 1.0])
            ray_cam /= np.linalg.norm(ray_cam)
            centre = cam.centre + cam.rotation.T @ ray_cam * dist * rng.uniform(0.9, 1.15)
            normal = tilted((cam.centre - centre) / np.linalg.norm(cam.centre - centre))
            pose = board_pose_facing(centre, normal, rng.uniform(-25, 25), board)
            if in_view(cam, pose):  # a person checks the whole board is in the picture
                poses.append(pose)
                i += 1
    mean_dir = np.mean([(c.centre - np.asarray(target)) / np.linalg.norm(c.centre - np.asarray(target)) for c in cameras], axis=0)
    mean_dir /= np.linalg.norm(mean_dir)
    for _ in range(shared):
        centre = np.asarray(shared_at if shared_at is not None else target) + rng.uniform(-0.06, 0.06, 3)
        poses.append(board_pose_facing(centre, tilted(mean_dir, 0.3), rng.uniform(-30, 30), board))
    return poses


def floor_board_pose(board: Board, origin_xy: Sequence[float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """The board lying face up on the floor (z = 0), its first inner corner at ``origin_xy``.

    Its frame flipped to z up (x, -y, -z) is the world that ``calibrate`` sets from a floor view,
    so with ``origin_xy = (0, 0)`` the calibrated world is the rig's MuJoCo world.
    """
    return np.diag([1.0, -1.0, -1.0]), np.array([origin_xy[0], origin_xy[1], 0.0])


# ----------------------------------------------------------------------------- robot with markers


@dataclass(frozen=True)
class Marker:
    """An ArUco marker on a plate fixed to a robot body.

    pos: (3,) marker centre in the body frame, m; normal: (3,) outward face direction in the body
    frame; size: side of the black square, m (the plate adds a white margin of one sixth of it
    per side); up: (3,) in-plane direction of the marker's top edge (any vector not along normal).
    colour: an RGB in [0, 1] makes it a coloured ball of diameter ``size`` instead (``aruco_id``
    and ``normal`` unused).
    """

    name: str
    aruco_id: int
    body: str
    pos: tuple[float, float, float]
    normal: tuple[float, float, float]
    size: float = 0.03
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    colour: tuple[float, float, float] | None = None


def solo8_markers(size: float = 0.032, foot_offset: float = 0.026) -> tuple[Marker, ...]:
    """The rig's marker layout on the Solo8.

    Feet: one marker per foot on the outer side, its centre ``foot_offset`` m outward from the foot
    centre along the leg's joint axis (y). The HFE and KFE axes are parallel to y, so this point
    is the foot centre shifted by ``foot_offset`` along the base's y axis whatever the joint angles.
    Base: two markers on each side face (front and rear half), for the base pose.
    """
    markers = []
    for i, leg in enumerate(("FL", "FR", "HL", "HR")):
        side = 1.0 if leg[1] == "L" else -1.0
        markers.append(Marker(f"{leg}_FOOT", i, f"{leg}_FOOT", (0.0, side * foot_offset, 0.0), (0.0, side, 0.0), size))
    base_half_width = 0.1046 + 0.004  # base box half width (URDF base mesh) + clearance, m
    for i, (name, x, side) in enumerate(
        (("BASE_LF", 0.09, 1.0), ("BASE_LH", -0.09, 1.0), ("BASE_RF", 0.09, -1.0), ("BASE_RH", -0.09, -1.0))
    ):
        markers.append(Marker(name, 4 + i, "base_link", (x, side * base_half_width, 0.0), (0.0, side, 0.0), size))
    return tuple(markers)


def solo8_feet_from_markers(seq, foot_offset: float = 0.026):
    """Foot-centre trajectories (T, 4, 3) m from the rig layout's triangulated markers.

    Each foot marker sits ``foot_offset`` outward of its foot along the base's y axis (see
    ``solo8_markers``); the base y axis comes from the four base side markers (left pair minus
    right pair). ``seq`` is a ``KeypointSeq`` with the layout's names. Order: FL, FR, HL, HR.
    """
    p = {n: seq.position(n) for n in ("BASE_LF", "BASE_LH", "BASE_RF", "BASE_RH")}
    y_axis = (p["BASE_LF"] + p["BASE_LH"]) / 2 - (p["BASE_RF"] + p["BASE_RH"]) / 2
    y_axis /= np.linalg.norm(y_axis, axis=1, keepdims=True)
    feet = []
    for leg in ("FL", "FR", "HL", "HR"):
        side = 1.0 if leg[1] == "L" else -1.0
        feet.append(seq.position(f"{leg}_FOOT") - side * foot_offset * y_axis)
    return np.stack(feet, axis=1)


def marker_image(dictionary: str, aruco_id: int, px: int = 96) -> np.ndarray:
    """(H, W) uint8: the ArUco marker ``px`` wide with a white margin of px / 6 per side."""
    import cv2

    img = cv2.aruco.generateImageMarker(aruco_dictionary(dictionary), aruco_id, px)
    pad = px // 6
    return np.pad(img, pad, constant_values=255)


@dataclass
class RobotFrames:
    """What the rig rendered: frames per camera, the true marker centres and the robot state.

    images: camera name -> (T, H, W, 3) uint8 RGB; markers: (T, M, 3) m world, in ``names`` order;
    feet: (T, 4, 3) m foot-frame origins (robot.foot_frames order); t: (T,) s.
    """

    t: np.ndarray
    images: dict[str, np.ndarray]
    names: tuple[str, ...]
    markers: np.ndarray
    feet: np.ndarray
    extra: dict = field(default_factory=dict)


class MarkerRobotScene:
    """The robot with ArUco markers, on its floor, seen by ``cameras``; moved kinematically."""

    def __init__(self, cameras: Sequence[CameraModel], robot_name: str = "solo8", markers: Sequence[Marker] | None = None,
                 dictionary: str = "4x4_50"):
        import mujoco

        import robots
        from robots.mjcf import build_spec

        self.robot = robots.load(robot_name)
        self.cameras = tuple(cameras)
        self.markers = tuple(markers) if markers is not None else solo8_markers()
        self.dictionary = dictionary
        spec = build_spec(self.robot, terrain="flat", visual=True)
        _setup_visual(spec, _max_size(self.cameras))
        for light in spec.lights:
            light.castshadow = False
        for mk in self.markers:
            body = spec.body(mk.body)
            if body is None:
                raise ValueError(f"marker '{mk.name}': no body '{mk.body}' in {robot_name}")
            body.add_site(name=f"marker_{mk.name}", pos=mk.pos, size=[0.002, 0, 0], group=_HIDDEN_GROUP)
            if mk.colour is not None:
                spec.add_material(name=f"marker_{mk.name}", rgba=[*mk.colour, 1.0], emission=0.8, specular=0.0, shininess=0.0)
                body.add_geom(name=f"marker_{mk.name}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[mk.size / 2, 0, 0],
                              pos=mk.pos, material=f"marker_{mk.name}", contype=0, conaffinity=0, mass=0)
                continue
            img = marker_image(dictionary, mk.aruco_id)
            plate = mk.size * img.shape[0] / 96  # plate side incl. the white margin (marker drawn 96 px)
            _textured_slab(spec, f"marker_{mk.name}", img, (plate / 2, plate / 2))
            z = np.asarray(mk.normal, dtype=float)
            z /= np.linalg.norm(z)
            up = np.asarray(mk.up, dtype=float)
            y = up - z * (up @ z)
            if np.linalg.norm(y) < 1e-6:  # up along the normal: any in-plane direction will do
                y = np.array([1.0, 0.0, 0.0]) - z * z[0]
            y /= np.linalg.norm(y)
            x = np.cross(y, z)
            rot = np.stack([x, y, z], axis=1)  # slab axes in the body frame
            body.add_geom(
                name=f"marker_{mk.name}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"marker_{mk.name}",
                material=f"marker_{mk.name}", pos=mk.pos, quat=_quat_wxyz(rot), contype=0, conaffinity=0, mass=0,
            )
        for cam in self.cameras:
            add_camera(spec, cam)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._renderers = _Renderers(self.model)
        self._site_ids = [self.model.site(f"marker_{m.name}").id for m in self.markers]
        self._foot_ids = [self.model.body(f).id for f in self.robot.foot_frames]
        self._joint_qpos = [self.model.jnt_qposadr[self.model.joint(n).id] for n in self.robot.joint_names]

    @property
    def marker_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.markers)

    def render(self, t: np.ndarray, q: np.ndarray, base_pos: np.ndarray, base_quat_xyzw: np.ndarray,
               progress: bool = False) -> RobotFrames:
        """Render a trajectory. t: (T,) s; q: (T, n) rad in robot joint order; base_pos: (T, 3) m;
        base_quat_xyzw: (T, 4) base orientation (x, y, z, w)."""
        import mujoco
        from tqdm import tqdm

        q = np.asarray(q, dtype=float)
        n_t = q.shape[0]
        images = {c.name: np.empty((n_t, c.size[1], c.size[0], 3), np.uint8) for c in self.cameras}
        markers = np.empty((n_t, len(self.markers), 3))
        feet = np.empty((n_t, len(self._foot_ids), 3))
        for k in tqdm(range(n_t), desc="render robot", disable=not progress):
            self.data.qpos[:3] = base_pos[k]
            x, y, z, w = base_quat_xyzw[k]
            self.data.qpos[3:7] = [w, x, y, z]
            self.data.qpos[self._joint_qpos] = q[k]
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)  # camera and light poses (not part of mj_kinematics)
            markers[k] = self.data.site_xpos[self._site_ids]
            feet[k] = self.data.xpos[self._foot_ids]
            for cam in self.cameras:
                images[cam.name][k] = self._renderers.render(self.data, cam)
        return RobotFrames(np.asarray(t, dtype=float), images, self.marker_names, markers, feet)

    def render_clip(self, clip, base_height: float = 0.30, base_pos: np.ndarray | None = None,
                    progress: bool = False) -> RobotFrames:
        """Render a ``dataset_tools.Clip`` (joint positions and base orientation). A clip carries no
        base position: the base is held at ``base_height`` m above the origin unless ``base_pos``
        (T, 3) m is given."""
        from dataset_tools.files import InputError

        if tuple(clip.joint_names) != self.robot.joint_names:
            raise InputError(f"clip joints {list(clip.joint_names)} differ from {self.robot.name}'s {list(self.robot.joint_names)}")
        n_t = clip.q.shape[0]
        pos = np.tile([0.0, 0.0, base_height], (n_t, 1)) if base_pos is None else np.asarray(base_pos, dtype=float)
        return self.render(np.asarray(clip.t_ns) * 1e-9, clip.q, pos, clip.base_quat_xyzw, progress)

    def close(self) -> None:
        self._renderers.close()


def demo_trajectory(robot, n_frames: int, fps: float = 30.0, height: float = 0.30) -> tuple[np.ndarray, ...]:
    """A known test motion: legs swinging about the default pose (trot-like phase offsets), the
    base held ``height`` m up with a small sway. Returns t (T,) s, q (T, n) rad, base_pos (T, 3) m,
    base_quat_xyzw (T, 4)."""
    t = np.arange(n_frames) / fps
    phase = 2 * np.pi * 1.5 * t  # 1.5 Hz gait
    offsets = np.array([0.0, np.pi, np.pi, 0.0])  # FL, FR, HL, HR: diagonal pairs in phase
    q = np.tile(robot.default_pose, (n_frames, 1))
    for leg in range(4):
        q[:, 2 * leg] += 0.35 * np.sin(phase + offsets[leg])
        q[:, 2 * leg + 1] += 0.45 * np.sin(phase + offsets[leg] + np.pi / 2)
    base_pos = np.stack([0.03 * np.sin(0.5 * phase), 0.01 * np.sin(phase), height + 0.01 * np.sin(2 * phase)], axis=1)
    yaw = 0.1 * np.sin(0.5 * phase)
    base_quat = np.stack([np.zeros(n_frames), np.zeros(n_frames), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)
    return t, q, base_pos, base_quat


def write_video(path, frames: np.ndarray, fps: float) -> None:
    """(T, H, W, 3) RGB uint8 -> lossless FFV1 AVI at ``path`` (written to a temporary name, then renamed)."""
    import cv2

    h, w = frames.shape[1:3]

    def write(tmp: Path) -> None:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"FFV1"), float(fps), (w, h))
        if not writer.isOpened():
            raise RuntimeError(f"{os.fspath(path)}: OpenCV cannot write FFV1 video here")
        try:
            for f in frames:
                writer.write(np.ascontiguousarray(f[:, :, ::-1]))
        finally:
            writer.release()

    write_atomic(path, write, suffix=".avi")
