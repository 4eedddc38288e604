"""A ChArUco board in a MuJoCo scene, seen by the rig's cameras: calibration images with truth.

``BoardScene`` builds a small world (the table, the rig cameras of ``SimConfig``, the board on
a mocap body) and renders the board at any pose. ``render_board_set`` writes a calibration
folder in the layout ``ocra calibrate`` reads (docs/calibrate.md):

    <out>/views/<k>/<cam>.png     the board held in front of the cameras (intrinsics, stereo)
    <out>/table/<cam>.png         the board lying on the table (sets the world frame)
    <out>/handeye/<k>/<cam>.png   the board held by the robot's gripper, the cameras fixed
    <out>/handeye/poses.json      {"<k>": T_base_tcp (4x4)} the robot's own end-effector poses
    <out>/truth.json              the simulator's K, T_world_cam, T_world_robot_base (metrics only)

The board texture maps onto the +z face of a thin box: board frame x = geom x, y = -geom y,
z = -geom z (into the board), origin at the face's (-x, +y) corner; a test checks detected
corners against their projection with the true cameras.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import mujoco
import numpy as np

from pipeline.calibration.board import BoardSpec
from pipeline.formats import Rig, write_json_atomic
from pipeline.geometry.se3 import make_T, so3_exp
from sim.config import SimConfig
from sim.render import RigRenderer, rig_cameras
from sim.scenes import look_xyaxes

_THICKNESS_M = 0.002
# The simulated robot's base: off the world origin and turned, so a calibration that ignored
# the base pose could not pass by accident.
DEFAULT_T_WORLD_BASE = make_T(so3_exp([0.0, 0.0, np.radians(30.0)]), [0.05, 0.35, 0.0])
# The board held in the gripper: 8 cm in front of the TCP, face toward -y of the TCP.
DEFAULT_T_TCP_BOARD = make_T(so3_exp([np.radians(90.0), 0.0, 0.0]), [-0.21, 0.0, 0.08])


def _f(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in v)


class BoardScene:
    """The rig's cameras looking at a ChArUco board that can be put anywhere (``place``)."""

    def __init__(self, spec: BoardSpec, cfg: SimConfig | None = None, width: int = 224,
                 height: int = 224, T_world_base: np.ndarray = DEFAULT_T_WORLD_BASE,
                 T_tcp_board: np.ndarray = DEFAULT_T_TCP_BOARD) -> None:
        self.spec, self.cfg = spec, cfg or SimConfig()
        self.width, self.height = width, height
        self.T_world_base, self.T_tcp_board = np.asarray(T_world_base, float), np.asarray(T_tcp_board, float)
        w, h = spec.size_m
        # board frame in the box geom's frame (see the module docstring)
        self._T_geom_board = make_T(np.diag([1.0, -1.0, -1.0]), [-w / 2, h / 2, _THICKNESS_M / 2])
        ok, png = cv2.imencode(".png", spec.image(px_per_square=160))
        if not ok:
            raise RuntimeError("could not encode the board texture")
        self.model = mujoco.MjModel.from_xml_string(self._xml(), {"board.png": png.tobytes()})
        self.data = mujoco.MjData(self.model)
        self.cameras = list(self.cfg.cameras)
        self._renderer = RigRenderer(self.model, self.cameras, width, height, fast=False)

    def _xml(self) -> str:
        w, h = self.spec.size_m
        off = max(640, self.width, self.height)
        cams = "".join(
            f'<camera name="{n}" pos="{_f(c.pos)}" xyaxes="{_f(look_xyaxes(c.pos, c.lookat))}" fovy="{c.fovy_deg:.9g}"/>'
            for n, c in self.cfg.cameras.items())
        return f"""<mujoco model="charuco_board">
  <visual><global offwidth="{off}" offheight="{off}"/>
    <headlight ambient=".55 .55 .55" diffuse=".45 .45 .45" specular="0 0 0"/></visual>
  <asset><texture name="board" type="2d" file="board.png"/>
    <material name="board" texture="board" texrepeat="1 1" specular="0" shininess="0"/></asset>
  <worldbody>
    <geom name="table" type="plane" size="1 1 0.01" rgba=".45 .42 .38 1"/>
    {cams}
    <body name="board" mocap="true">
      <geom type="box" size="{w / 2:.9g} {h / 2:.9g} {_THICKNESS_M / 2:.9g}" material="board"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>"""

    def place(self, T_world_board: np.ndarray) -> None:
        T_world_geom = np.asarray(T_world_board, float) @ np.linalg.inv(self._T_geom_board)
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T_world_geom[:3, :3]).reshape(-1))
        self.data.mocap_pos[0], self.data.mocap_quat[0] = T_world_geom[:3, 3], q
        mujoco.mj_forward(self.model, self.data)

    def place_held(self, T_base_tcp: np.ndarray) -> None:
        """The board in the robot's gripper at the end-effector pose ``T_base_tcp``."""
        self.place(self.T_world_base @ np.asarray(T_base_tcp, float) @ self.T_tcp_board)

    def render(self) -> np.ndarray:
        """(C, H, W, 3) uint8, one image per rig camera."""
        return self._renderer.render(self.data)[0]

    def truth(self) -> Rig:
        cams = rig_cameras(self.model, self.data, self.cameras, self.width, self.height)
        return Rig(cameras=cams, T_world_robot_base=self.T_world_base.copy())

    def close(self) -> None:
        self._renderer.close()

    # ------------------------------------------------------------------ poses a test draws

    def facing_pose(self, rng: np.random.Generator, distance: tuple[float, float] = (0.4, 0.6),
                    tilt_deg: float = 40.0) -> np.ndarray:
        """A board pose in front of the cameras, centred near their mean line of sight, facing
        them with a random tilt (the views intrinsics and the stereo pose are solved from).
        Redrawn until the whole board is above the table (a board cut by the table would show
        false corners along the cut)."""
        pos = np.mean([c.pos for c in self.cfg.cameras.values()], axis=0)
        look = np.mean([c.lookat for c in self.cfg.cameras.values()], axis=0) - pos
        fwd = look / np.linalg.norm(look)
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        R_face = np.stack([right, down, fwd], axis=1)  # board z (into the board) along the sight line
        w, h = self.spec.size_m
        outline = np.array([[0, 0, 0], [w, 0, 0], [0, h, 0], [w, h, 0]])
        for _ in range(1000):
            centre = (pos + rng.uniform(*distance) * fwd + rng.uniform(-0.06, 0.06) * right
                      + rng.uniform(-0.08, 0.02) * down)
            tilt = np.radians(tilt_deg) * rng.uniform(-1, 1, 2)
            R = R_face @ so3_exp([tilt[0], tilt[1], np.radians(rng.uniform(-15, 15))])
            T = make_T(R, centre - R @ [w / 2, h / 2, 0.0])
            if (outline @ T[:3, :3].T + T[:3, 3])[:, 2].min() > 0.02:
                return T
        raise ValueError("no board pose above the table: bring the cameras higher or the board closer")

    def table_pose(self, origin_m=(0.0, 0.0, 0.0)) -> np.ndarray:
        """The board lying face up with its origin corner at ``origin_m`` (world), board x =
        world x, board y = world -y (the world frame ``ocra calibrate`` sets from it)."""
        return make_T(np.diag([1.0, -1.0, -1.0]), np.asarray(origin_m, float) + [0, 0, _THICKNESS_M])

    def held_tcp_pose(self, rng: np.random.Generator) -> np.ndarray:
        """A random end-effector pose (robot base frame) that shows the held board to the cameras."""
        T_world_board = self.facing_pose(rng, tilt_deg=30.0)
        return np.linalg.inv(self.T_world_base) @ T_world_board @ np.linalg.inv(self.T_tcp_board)


def _write_png(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.png")
    cv2.imwrite(str(tmp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    os.replace(tmp, path)


def render_board_set(out: str | os.PathLike, spec: BoardSpec, *, seed: int = 0, views: int = 12,
                     handeye_views: int = 12, width: int = 224, height: int = 224,
                     table_origin_m=(-0.21, 0.05, 0.0), cfg: SimConfig | None = None) -> Path:
    """Render a calibration folder (module docstring) of ``views`` + 1 + ``handeye_views`` shots."""
    out = Path(out)
    rng = np.random.default_rng(seed)
    scene = BoardScene(spec, cfg, width, height)
    try:
        for k in range(views):
            scene.place(scene.facing_pose(rng))
            for cam, img in zip(scene.cameras, scene.render()):
                _write_png(out / "views" / f"{k:03d}" / f"{cam}.png", img)
        scene.place(scene.table_pose(table_origin_m))
        for cam, img in zip(scene.cameras, scene.render()):
            _write_png(out / "table" / f"{cam}.png", img)
        poses = {}
        for k in range(handeye_views):
            T = scene.held_tcp_pose(rng)
            scene.place_held(T)
            poses[f"{k:03d}"] = T.tolist()
            for cam, img in zip(scene.cameras, scene.render()):
                _write_png(out / "handeye" / f"{k:03d}" / f"{cam}.png", img)
        write_json_atomic(out / "handeye" / "poses.json", poses)
        truth = scene.truth().to_dict()
        truth["table_origin_m"] = scene.table_pose(table_origin_m)[:3, 3].tolist()  # the board's face
        write_json_atomic(out / "truth.json", truth)
    finally:
        scene.close()
    return out


