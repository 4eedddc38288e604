"""Scene building blocks, as MJCF built in code: a textured table in a room, lights, cameras,
cups and boxes, 2-3 distractors (sim/clutter.py) and a swappable gripper, randomised per
episode from a seeded Generator.

World frame (= rig frame): origin at the centre of the table top, z up, y away from the
cameras, x to the cameras' right. Every labelled object is one free body whose frame is its
collision geom's centre, so truth ``object_poses`` and the ``shape`` in truth attrs agree.

What a task puts on the table is its world's (sim/tasks/<world>.py: ``scene(rng, cfg,
variant)`` returns a ``Layout``). ``build_scene(task, rng, cfg, gripper="demonstrator",
variant=None, world=None)`` adds the room, the clutter and the gripper and returns a ``Scene``
(the MJCF string plus what the demonstrator and the truth recorder need); ``scene_xml``
returns only the string.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.formats import Prompts
from sim.clutter import (DISTRACTOR_COLOURS, FLOOR_Z, TABLE_CENTRE_Y, TABLE_HALF, Occupancy, _f, distractors,
                         look_xyaxes, varied_distractors, yaw_quat)
from sim.config import SimConfig
from sim.grippers import GripperParts, GripperSpec, demonstrator_gripper
from sim.randomise import Look
from sim.robot_gripper import robot_gripper

# The gripper builders (``build_scene(..., gripper=)``): the demonstrator's hand-held tool
# (sim/grippers.py) and the robot evaluation env's gripper (sim/robot_gripper.py).
GRIPPERS: dict[str, Callable[..., GripperParts]] = {"demonstrator": demonstrator_gripper, "robot": robot_gripper}

# --------------------------------------------------------------------------- task objects

CUP_RADIUS = 0.033
CUP_HALF_HEIGHT = 0.035  # 70 mm tall
CUP_MASS_EMPTY = 0.05
CUP_MASS_WEIGHTED = 0.30
CUP_RGBA = (0.78, 0.07, 0.06, 1.0)


@dataclass(frozen=True)
class SceneObject:
    """A labelled task object (segmentation label = ``label``)."""

    name: str  # the prompt, e.g. "red cup"
    body: str  # MJCF body (and geom) name
    label: int  # 1 = manipulated, 2.. = context in prompt order
    role: str  # "manipulated" | "context"
    shape: dict[str, Any]  # in the body frame (= geom centre)
    mass_kg: float
    pos: tuple[float, float, float]  # start position (world)
    yaw: float  # start yaw (rad)

    def to_attrs(self) -> dict[str, Any]:
        return {"name": self.name, "label": self.label, "role": self.role,
                "shape": dict(self.shape), "mass_kg": self.mass_kg, "body": self.body}

    @property
    def half_width(self) -> float:
        """Half the widest horizontal extent: how far open fingers must clear the object's axis."""
        s = self.shape
        if s["type"] == "prism":  # its corners: the circumradius
            return float(s["across_flats"] / 2 / np.cos(np.pi / int(s["sides"])))
        return s["radius"] if s["type"] in ("cylinder", "sphere") else float(max(s["half_extents"][:2]))

    @property
    def top_z_offset(self) -> float:
        """Height of the object's top surface above its frame origin."""
        s = self.shape
        if s["type"] == "sphere":
            return s["radius"]
        return s["half_height"] if s["type"] in ("cylinder", "prism") else s["half_extents"][2]


@dataclass
class Scene:
    task: str
    xml: str
    objects: list[SceneObject]  # labelled objects in label order (object 0 = manipulated)
    prompts: Prompts
    place_on: str  # name of the object the manipulated one must end on
    gripper: GripperSpec
    cameras: list[str]
    extra: dict[str, Any] = field(default_factory=dict)  # goes to meta.json "extra"
    distractors: list[dict[str, Any]] = field(default_factory=list)
    world: str = ""  # the sim/tasks world that built it

    @property
    def manipulated(self) -> SceneObject:
        return self.objects[0]

    def object(self, name: str) -> SceneObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"scene has no object {name!r}; has {[o.name for o in self.objects]}")

    def body_labels(self) -> dict[str, int]:
        return {o.body: o.label for o in self.objects}


# --------------------------------------------------------------------------- helpers


# --------------------------------------------------------------------------- shared pieces


def _room_assets(rng: np.random.Generator, look: Look | None = None) -> str:
    look = look or Look()
    tint = 1.0 + 0.06 * (rng.random(3) - 0.5)
    wood1 = np.clip(np.array(look.table_rgb or [0.62, 0.52, 0.40]) * tint, 0, 1)
    wood2 = np.clip(wood1 * 0.93, 0, 1)
    mark = np.clip(wood1 * 0.72, 0, 1)
    wall = 0.72 + 0.1 * rng.random()
    wall = look.wall if look.wall is not None else wall
    # 48 texels a tile at 7 tiles a metre; a randomised scale keeps the texels per metre
    repeat = look.table_repeat or 7
    table_px = int(round(48 * 7 / repeat))
    marks = look.table_marks if look.table_marks is not None else 0.16
    floor, floor_mark = 'rgb1=".36 .37 .39" rgb2=".30 .31 .33"', 'markrgb=".45 .45 .46"'
    if look.floor_rgb is not None:
        f1 = np.array(look.floor_rgb)
        floor, floor_mark = f'rgb1="{_f(*f1)}" rgb2="{_f(*(f1 * 0.84))}"', f'markrgb="{_f(*np.clip(f1 * 1.24, 0, 1))}"'
    return f"""
    <texture name="tex_table" type="2d" builtin="checker" rgb1="{_f(*wood1)}" rgb2="{_f(*wood2)}"
             mark="random" random="{marks:.6g}" markrgb="{_f(*mark)}" width="{table_px}" height="{table_px}"/>
    <material name="mat_table" texture="tex_table" texrepeat="{repeat} {repeat}" texuniform="true"
              specular="0.15" shininess="0.2"/>
    <material name="mat_table_edge" rgba="{_f(*(wood1 * 0.7), 1)}"/>
    <texture name="tex_floor" type="2d" builtin="checker" {floor}
             mark="random" random="0.05" {floor_mark} width="64" height="64"/>
    <material name="mat_floor" texture="tex_floor" texrepeat="2 2" texuniform="true" specular="0.05"/>
    <texture name="tex_wall" type="2d" builtin="flat" rgb1="{_f(wall, wall * 0.98, wall * 0.94)}"
             mark="random" random="0.04" markrgb="{_f(wall * 0.9, wall * 0.88, wall * 0.85)}"
             width="128" height="128"/>
    <material name="mat_wall" texture="tex_wall" texrepeat="3 3" texuniform="true" specular="0"/>
    <texture name="tex_box" type="2d" builtin="flat" rgb1=".56 .37 .20" mark="random" random="0.08"
             markrgb=".48 .31 .16" width="32" height="32"/>
    <material name="mat_box" texture="tex_box" texrepeat="30 30" texuniform="true" specular="0.05"/>
    <material name="mat_tape" rgba=".74 .62 .44 1" specular="0.3" shininess="0.4"/>
    <material name="mat_cup" rgba="{_f(*CUP_RGBA)}" specular="0.5" shininess="0.6"/>
    <material name="mat_cup_inside" rgba=".45 .03 .03 1" specular="0.1"/>
    <material name="mat_tray_white" rgba=".92 .92 .90 1" specular="0.1" shininess="0.2"/>
    <material name="mat_tray_black" rgba=".06 .06 .07 1" specular="0.2" shininess="0.3"/>""" + "".join(
        f'\n    <material name="mat_{name.replace(" ", "_")}" rgba="{_f(*rgba, 1)}" specular="0.3" shininess="0.4"/>'
        for name, rgba in DISTRACTOR_COLOURS.items())


def _room_body(rng: np.random.Generator, look: Look | None = None) -> str:
    look = look or Look()
    key = 0.55 + 0.15 * rng.random()
    kx, ky = 0.5 * (rng.random() - 0.5), 0.3 * (rng.random() - 0.5)
    key_pos = look.key_pos or (0.35 + kx, -0.35 + ky, 1.6)
    key_dir = (-0.22, 0.25, -1) if look.key_pos is None else np.subtract((0.0, TABLE_CENTRE_Y, 0.0), key_pos)
    key_rgb = look.key_rgb or (key, key, key * 0.97)
    fill_rgb = ".22 .22 .24" if look.fill is None else _f(look.fill, look.fill, look.fill * 1.09)
    tx, ty, tz = TABLE_HALF
    legs = "".join(
        f'<geom type="box" size="0.025 0.025 {_f((-FLOOR_Z - 2 * tz) / 2)}" '
        f'pos="{_f(sx * (tx - 0.05), TABLE_CENTRE_Y + sy * (ty - 0.05), (FLOOR_Z - 2 * tz) / 2)}" '
        f'material="mat_table_edge"/>'
        for sx in (-1, 1) for sy in (-1, 1))
    return f"""
    <light name="key" type="spot" pos="{_f(*key_pos)}" dir="{_f(*key_dir)}"
           diffuse="{_f(*key_rgb)}" specular=".25 .25 .25" cutoff="60" exponent="2"
           castshadow="true"/>
    <light name="fill" type="directional" pos="-0.6 0.2 1.5" dir="0.35 -0.15 -1"
           diffuse="{fill_rgb}" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 {FLOOR_Z}" material="mat_floor"/>
    <geom name="wall_back" type="box" size="3 0.02 1.5" pos="0 1.25 {FLOOR_Z + 1.5}" material="mat_wall"/>
    <geom name="wall_left" type="box" size="0.02 3 1.5" pos="-1.6 0 {FLOOR_Z + 1.5}" material="mat_wall"/>
    <geom name="wall_right" type="box" size="0.02 3 1.5" pos="1.6 0 {FLOOR_Z + 1.5}" material="mat_wall"/>
    <body name="table" pos="0 {TABLE_CENTRE_Y} 0">
      <geom name="table_top" type="box" size="{_f(tx, ty, tz)}" pos="0 0 {-tz}" material="mat_table"
            friction="0.8 0.005 0.0001"/>
    </body>
    {legs}"""


def _camera_xml(cfg: SimConfig) -> str:
    out = []
    for name, cam in cfg.cameras.items():
        out.append(f'<camera name="{name}" pos="{_f(*cam.pos)}" xyaxes="{_f(*look_xyaxes(cam.pos, cam.lookat))}" '
                   f'fovy="{cam.fovy_deg:.6g}"/>')
    return "\n    ".join(out)


def cup_xml(obj: SceneObject, inertia_scale: float = 1.0, material: str = "mat_cup") -> str:
    """An open cup: a cylinder of ``obj.shape``'s radius and half height, its inside dark."""
    r, hh, m = obj.shape["radius"], obj.shape["half_height"], obj.mass_kg
    # A thin-walled plastic cup has more inertia per mass than a solid cylinder; a weight at
    # its bottom is closer to solid. Either way the inertia scales with the mass.
    ixx = inertia_scale * m * (3 * r * r + 4 * hh * hh) / 12
    izz = inertia_scale * m * r * r / 2
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}" quat="{_f(*yaw_quat(obj.yaw))}">
      <freejoint name="{obj.body}"/>
      <inertial pos="0 0 0" mass="{m:.6g}" diaginertia="{_f(ixx, ixx, izz)}"/>
      <geom name="{obj.body}" type="cylinder" size="{_f(r, hh)}" material="{material}"
            friction="0.8 0.005 0.0001"/>
      <geom name="{obj.body}_inside" type="cylinder" size="{_f(r - 0.0035, 0.0001)}" pos="0 0 {hh + 0.0001:.6g}"
            material="mat_cup_inside" contype="0" conaffinity="0"/>
    </body>"""


def box_xml(obj: SceneObject, material: str, tape: bool = False) -> str:
    hx, hy, hz = obj.shape["half_extents"]
    tape_xml = (f'<geom name="{obj.body}_tape" type="box" size="{_f(0.018, hy + 0.0002, 0.0001)}" '
                f'pos="0 0 {hz + 0.0001:.6g}" material="mat_tape" contype="0" conaffinity="0"/>'
                if tape else "")
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}" quat="{_f(*yaw_quat(obj.yaw))}">
      <freejoint name="{obj.body}"/>
      <geom name="{obj.body}" type="box" size="{_f(hx, hy, hz)}" material="{material}" mass="{obj.mass_kg:.6g}"
            friction="0.8 0.005 0.0001"/>
      {tape_xml}
    </body>"""


# --------------------------------------------------------------------------- a scene


@dataclass
class Layout:
    """What a task world puts on the table (its ``scene(rng, cfg, variant)`` returns one)."""

    objects: list[SceneObject]  # labelled objects in label order (object 0 = manipulated)
    place_on: str  # the object the manipulated one must end on (its name)
    keepout: list[tuple]  # footprints clutter must avoid (Occupancy shapes)
    objects_xml: str  # the objects' MJCF bodies (cup_xml, box_xml or the world's own)
    extra: dict[str, Any] = field(default_factory=dict)  # goes to meta.json "extra"
    # MuJoCo <option> flags the objects need enabled, e.g. ("speculative",): thin tool geoms
    # (a 2 mm broom head) need speculative contacts so a fast push does not tunnel through them
    enable_flags: tuple[str, ...] = ()


def hand_start_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Where the demonstrator's hand waits before the demonstration: up and back, in view."""
    pos = np.array([rng.uniform(-0.08, 0.08), rng.uniform(0.12, 0.20), rng.uniform(0.17, 0.22)])
    return pos, np.array(yaw_quat(rng.uniform(-0.3, 0.3)))


def build_scene(task: str, rng: np.random.Generator, cfg: SimConfig | None = None,
                gripper: str = "demonstrator", variant: str | None = None, world: str | None = None,
                look: Look | None = None) -> Scene:
    """A randomised scene of ``task``'s world (``world``, else params.yaml's tasks.<task>.world,
    else the task's name). ``variant`` picks a world's scene variant (weight_sort: "empty" |
    "weighted"; None: the world draws it). ``gripper`` picks the gripper builder. ``look``: the
    lights and textures that override the room's (sim/randomise.py); the scene's own draws from
    ``rng`` are the same with or without it."""
    from sim.tasks import world_for

    cfg = cfg or SimConfig()
    w = world_for(task, world=world)
    if gripper not in GRIPPERS:
        raise ValueError(f"unknown gripper {gripper!r}; known: {', '.join(GRIPPERS)}")
    layout = w.scene(rng, cfg, variant)
    lo, hi = cfg.distractors
    n_distract = int(rng.integers(lo, hi + 1))
    distract_xml, distract_info = distractors(rng, Occupancy(), layout.keepout, n_distract, cfg)
    if look is not None and look.clutter_seed is not None:
        # randomised clutter replaces the usual one, which is still drawn above: the scene's
        # stream (the hand's start, the gripper) then draws what it draws without randomising
        distract_xml, distract_info = varied_distractors(np.random.default_rng(look.clutter_seed), Occupancy(),
                                                         layout.keepout, cfg.randomise.distractor_count, cfg)
    start_pos, start_quat = hand_start_pose(rng)
    parts: GripperParts = GRIPPERS[gripper](rng, start_pos, start_quat)
    xml = _assemble(task, cfg, _room_assets(rng, look) + w.assets, _room_body(rng, look), layout.objects_xml,
                    distract_xml, parts, layout.enable_flags, look)
    return Scene(task=task, xml=xml, objects=layout.objects, prompts=w.prompts, place_on=layout.place_on,
                 gripper=parts.spec, cameras=cfg.camera_names, extra=dict(layout.extra),
                 distractors=distract_info, world=w.name)


def scene_xml(task: str, rng: np.random.Generator, cfg: SimConfig | None = None,
              gripper: str = "demonstrator", variant: str | None = None, world: str | None = None) -> str:
    """The MJCF string of ``build_scene`` (e.g. to open in ``python -m mujoco.viewer``)."""
    return build_scene(task, rng, cfg, gripper, variant, world).xml


def _assemble(task: str, cfg: SimConfig, room_assets: str, room_body: str, objects_xml: str,
              distract_xml: str, g: GripperParts, enable_flags: tuple[str, ...] = (),
              look: Look | None = None) -> str:
    off = max(640, cfg.width, cfg.height)
    headlight = 'ambient=".28 .28 .28" diffuse=".32 .32 .32"'
    if look is not None and look.ambient is not None:
        headlight = f'ambient="{_f(*[look.ambient] * 3)}" diffuse="{_f(*[look.headlight] * 3)}"'

    option = f'timestep="{cfg.timestep:.6g}" integrator="implicitfast" cone="elliptic" impratio="10"'
    flags = " ".join(f'{name}="enable"' for name in enable_flags)
    option_xml = f"<option {option}><flag {flags}/></option>" if flags else f"<option {option}/>"
    return f"""<mujoco model="ocra_{task}">
  <compiler angle="radian" autolimits="true"/>
  {option_xml}
  <statistic extent="2" center="0 0 0.2"/>
  <visual>
    <global offwidth="{off}" offheight="{off}"/>
    <quality shadowsize="2048" offsamples="4"/>
    <headlight {headlight} specular="0 0 0"/>
    <map znear="0.01" zfar="50"/>
  </visual>
  <asset>{room_assets}{g.assets}
  </asset>
  <worldbody>{room_body}
    {_camera_xml(cfg)}
    {objects_xml}
    {distract_xml}
    {g.worldbody}
  </worldbody>
  <equality>{g.equality}
  </equality>
  <actuator>{g.actuators}
  </actuator>
  <contact>{g.contact}
  </contact>
</mujoco>
"""
