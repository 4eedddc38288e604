"""Task scenes as MJCF built in code: a textured table in a room, lights, the task objects,
2-3 distractors and a swappable gripper, randomised per episode from a seeded Generator.

World frame (= rig frame): origin at the centre of the table top, z up, y away from the
cameras, x to the cameras' right. Every labelled object is one free body whose frame is its
collision geom's centre, so truth ``object_poses`` and the ``shape`` in truth attrs agree.

Tasks (``TASKS``):

- ``stack``: a red plastic cup is carried onto a brown cardboard box.
  Prompts: "red cup", context ["brown box"].
- ``weight_sort``: an identical-looking red cup, empty (50 g) or weighted (300 g), goes onto
  the white tray when empty and the black tray when weighted.
  Prompts: "red cup", context ["white tray", "black tray"].

``build_scene(task, rng, cfg, gripper="demonstrator")`` returns a ``Scene`` (the MJCF string
plus what the demonstrator and the truth recorder need); ``scene_xml`` returns only the string.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.formats import Prompts
from sim.config import TASKS, SimConfig
from sim.grippers import GRIPPERS, GripperParts, GripperSpec

# --------------------------------------------------------------------------- task objects

CUP_RADIUS = 0.033
CUP_HALF_HEIGHT = 0.035  # 70 mm tall
CUP_MASS_EMPTY = 0.05
CUP_MASS_WEIGHTED = 0.30
CUP_RGBA = (0.78, 0.07, 0.06, 1.0)
BOX_HALF = (0.055, 0.05, 0.04)  # 110 x 100 x 80 mm
BOX_MASS = 0.4
TRAY_HALF = (0.07, 0.065, 0.005)  # 140 x 130 x 10 mm mats
TRAY_MASS = 0.25

TABLE_HALF = (0.55, 0.42, 0.015)
TABLE_CENTRE_Y = 0.05
FLOOR_Z = -0.75

# Distractor palette: nothing red, brown, white or black (the task objects' colour words).
DISTRACTOR_COLOURS = {
    "blue": (0.14, 0.33, 0.78), "green": (0.18, 0.58, 0.24), "yellow": (0.92, 0.80, 0.14),
    "purple": (0.50, 0.26, 0.66), "teal": (0.08, 0.58, 0.60), "light blue": (0.45, 0.70, 0.95),
}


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
    def top_z_offset(self) -> float:
        """Height of the object's top surface above its frame origin."""
        s = self.shape
        return s["half_height"] if s["type"] == "cylinder" else s["half_extents"][2]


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


def _f(*v: float) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def look_xyaxes(pos, lookat) -> tuple[float, ...]:
    """MuJoCo camera ``xyaxes`` (image right, image up) for a camera at ``pos`` looking at
    ``lookat`` with a horizontal image x axis (no roll)."""
    pos, lookat = np.asarray(pos, float), np.asarray(lookat, float)
    fwd = lookat - pos
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return tuple(right) + tuple(up)


def _in_view(cfg: SimConfig, point, margin: float = 0.08) -> bool:
    """Whether ``point`` projects inside every configured camera's image (``margin`` as a
    fraction of the image, keeps clutter from being cut by the image border)."""
    p = np.asarray(point, float)
    aspect = cfg.width / cfg.height
    for cam in cfg.cameras.values():
        ax = np.asarray(look_xyaxes(cam.pos, cam.lookat))
        right, up = ax[:3], ax[3:]
        fwd = np.cross(up, right)  # MuJoCo cameras look along -z = up x right
        d = p - np.asarray(cam.pos, float)
        z = d @ fwd
        if z <= 0:
            return False
        t = math.tan(math.radians(cam.fovy_deg) / 2)
        x, y = (d @ right) / (z * t * aspect), (d @ up) / (z * t)
        if abs(x) > 1 - 2 * margin or abs(y) > 1 - 2 * margin:
            return False
    return True


class _Occupancy:
    """Footprints on the table as a 4 mm grid, for rejection sampling of object placements."""

    RES = 0.004

    def __init__(self) -> None:
        xs = np.arange(-TABLE_HALF[0], TABLE_HALF[0], self.RES)
        ys = np.arange(TABLE_CENTRE_Y - TABLE_HALF[1], TABLE_CENTRE_Y + TABLE_HALF[1], self.RES)
        self.gx, self.gy = np.meshgrid(xs, ys)
        self.occ = np.zeros(self.gx.shape, bool)

    def _dist(self, fp: tuple) -> np.ndarray:
        if fp[0] == "circle":
            _, x, y, r = fp
            return np.hypot(self.gx - x, self.gy - y) - r
        _, x, y, hx, hy, yaw = fp
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = self.gx - x, self.gy - y
        lx, ly = np.abs(c * dx + s * dy) - hx, np.abs(-s * dx + c * dy) - hy
        outside = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0))
        return outside + np.minimum(np.maximum(lx, ly), 0)

    def free(self, fp: tuple, margin: float) -> bool:
        return not np.any(self.occ & (self._dist(fp) <= margin))

    def add(self, fp: tuple, margin: float = 0.0) -> None:
        self.occ |= self._dist(fp) <= margin


# --------------------------------------------------------------------------- shared pieces


def _room_assets(rng: np.random.Generator) -> str:
    tint = 1.0 + 0.06 * (rng.random(3) - 0.5)
    wood1 = np.clip(np.array([0.62, 0.52, 0.40]) * tint, 0, 1)
    wood2 = np.clip(wood1 * 0.93, 0, 1)
    mark = np.clip(wood1 * 0.72, 0, 1)
    wall = 0.72 + 0.1 * rng.random()
    return f"""
    <texture name="tex_table" type="2d" builtin="checker" rgb1="{_f(*wood1)}" rgb2="{_f(*wood2)}"
             mark="random" random="0.16" markrgb="{_f(*mark)}" width="48" height="48"/>
    <material name="mat_table" texture="tex_table" texrepeat="7 7" texuniform="true"
              specular="0.15" shininess="0.2"/>
    <material name="mat_table_edge" rgba="{_f(*(wood1 * 0.7), 1)}"/>
    <texture name="tex_floor" type="2d" builtin="checker" rgb1=".36 .37 .39" rgb2=".30 .31 .33"
             mark="random" random="0.05" markrgb=".45 .45 .46" width="64" height="64"/>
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


def _room_body(rng: np.random.Generator) -> str:
    key = 0.55 + 0.15 * rng.random()
    kx, ky = 0.5 * (rng.random() - 0.5), 0.3 * (rng.random() - 0.5)
    tx, ty, tz = TABLE_HALF
    legs = "".join(
        f'<geom type="box" size="0.025 0.025 {_f((-FLOOR_Z - 2 * tz) / 2)}" '
        f'pos="{_f(sx * (tx - 0.05), TABLE_CENTRE_Y + sy * (ty - 0.05), (FLOOR_Z - 2 * tz) / 2)}" '
        f'material="mat_table_edge"/>'
        for sx in (-1, 1) for sy in (-1, 1))
    return f"""
    <light name="key" type="spot" pos="{_f(0.35 + kx, -0.35 + ky, 1.6)}" dir="{_f(-0.22, 0.25, -1)}"
           diffuse="{_f(key, key, key * 0.97)}" specular=".25 .25 .25" cutoff="60" exponent="2"
           castshadow="true"/>
    <light name="fill" type="directional" pos="-0.6 0.2 1.5" dir="0.35 -0.15 -1"
           diffuse=".22 .22 .24" specular="0 0 0" castshadow="false"/>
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


def _cup_xml(obj: SceneObject, inertia_scale: float = 1.0) -> str:
    r, hh, m = CUP_RADIUS, CUP_HALF_HEIGHT, obj.mass_kg
    # A thin-walled plastic cup has more inertia per mass than a solid cylinder; a weight at
    # its bottom is closer to solid. Either way the inertia scales with the mass.
    ixx = inertia_scale * m * (3 * r * r + 4 * hh * hh) / 12
    izz = inertia_scale * m * r * r / 2
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}" quat="{_f(*yaw_quat(obj.yaw))}">
      <freejoint name="{obj.body}"/>
      <inertial pos="0 0 0" mass="{m:.6g}" diaginertia="{_f(ixx, ixx, izz)}"/>
      <geom name="{obj.body}" type="cylinder" size="{_f(r, hh)}" material="mat_cup"
            friction="0.8 0.005 0.0001"/>
      <geom name="{obj.body}_inside" type="cylinder" size="{_f(r - 0.0035, 0.0001)}" pos="0 0 {hh + 0.0001:.6g}"
            material="mat_cup_inside" contype="0" conaffinity="0"/>
    </body>"""


def _box_xml(obj: SceneObject, material: str, tape: bool = False) -> str:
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


def _distractors(rng: np.random.Generator, occ: _Occupancy, keepout: list[tuple], n: int,
                 cfg: SimConfig) -> tuple[str, list[dict]]:
    """Static clutter in colours no prompt uses; never in a task object's line of sight."""
    for fp in keepout:
        occ.add(fp)
    colours = list(DISTRACTOR_COLOURS)
    rng.shuffle(colours)
    xml, info = [], []
    for i in range(n):
        kind = ["box", "cylinder", "book", "ball"][int(rng.integers(4))]
        colour = colours[i % len(colours)]
        for _ in range(200):
            x = rng.uniform(-0.30, 0.30)
            y = rng.uniform(-0.22, 0.32)
            yaw = rng.uniform(-math.pi, math.pi)
            if kind == "box":
                size = (rng.uniform(0.018, 0.03), rng.uniform(0.018, 0.03), rng.uniform(0.015, 0.035))
                fp = ("rect", x, y, size[0], size[1], yaw)
            elif kind == "book":
                size = (rng.uniform(0.05, 0.075), rng.uniform(0.035, 0.05), rng.uniform(0.008, 0.015))
                fp = ("rect", x, y, size[0], size[1], yaw)
            elif kind == "cylinder":
                size = (rng.uniform(0.015, 0.028), rng.uniform(0.02, 0.05))
                fp = ("circle", x, y, size[0])
            else:
                size = (rng.uniform(0.018, 0.03),)
                fp = ("circle", x, y, size[0])
            if occ.free(fp, margin=0.03) and _in_view(cfg, (x, y, size[-1])):
                break
        else:
            continue  # table too full: fewer distractors
        occ.add(fp)
        name = f"distractor{i}"
        gtype = {"box": "box", "book": "box", "cylinder": "cylinder", "ball": "sphere"}[kind]
        z = size[-1] if gtype != "sphere" else size[0]
        xml.append(f"""
    <body name="{name}" pos="{_f(x, y, z)}" quat="{_f(*yaw_quat(yaw))}">
      <geom name="{name}" type="{gtype}" size="{_f(*size)}" material="mat_{colour.replace(' ', '_')}"/>
    </body>""")
        info.append({"name": name, "kind": kind, "colour": colour, "pos": [x, y, z], "size": list(size)})
    return "".join(xml), info


def _sight_keepout(x: float, y: float, half_width: float) -> tuple:
    """The strip between an object and the cameras (at -y), where clutter would occlude it."""
    depth = 0.35
    return ("rect", x, y - depth / 2, half_width, depth / 2, 0.0)


# --------------------------------------------------------------------------- tasks


def _layout_stack(rng: np.random.Generator) -> tuple[list[SceneObject], str, list[tuple]]:
    side = 1.0 if rng.random() < 0.5 else -1.0  # cup on the left (side=1) or the right
    for _ in range(500):
        mid, dx = rng.uniform(-0.025, 0.025), rng.uniform(0.14, 0.21)
        cx, cy = mid - side * dx / 2, rng.uniform(-0.10, 0.06)
        bx, by = mid + side * dx / 2, rng.uniform(-0.06, 0.08)
        byaw = rng.uniform(-0.5, 0.5)
        occ = _Occupancy()
        occ.add(("rect", bx, by, BOX_HALF[0], BOX_HALF[1], byaw))
        # the open fingers reach ~58 mm from the cup axis: keep 75 mm to the box
        if occ.free(("circle", cx, cy, 0.0), margin=0.075):
            break
    else:  # pragma: no cover - the ranges above always admit layouts
        raise RuntimeError("stack: no collision-free layout found")
    cup = SceneObject("red cup", "cup", 1, "manipulated",
                      {"type": "cylinder", "radius": CUP_RADIUS, "half_height": CUP_HALF_HEIGHT},
                      CUP_MASS_EMPTY, (cx, cy, CUP_HALF_HEIGHT), rng.uniform(-math.pi, math.pi))
    box = SceneObject("brown box", "box", 2, "context",
                      {"type": "box", "half_extents": list(BOX_HALF)}, BOX_MASS, (bx, by, BOX_HALF[2]), byaw)
    keepout = [("circle", cx, cy, 0.10), ("rect", bx, by, BOX_HALF[0] + 0.05, BOX_HALF[1] + 0.05, byaw),
               ("rect", (cx + bx) / 2, (cy + by) / 2, abs(bx - cx) / 2, 0.06, 0.0),
               _sight_keepout(cx, cy, 0.08), _sight_keepout(bx, by, 0.11)]
    return [cup, box], "brown box", keepout


def _layout_weight_sort(rng: np.random.Generator, weight_class: str, white_side: str = "random",
                        ) -> tuple[list[SceneObject], str, list[tuple]]:
    drawn_left = rng.random() < 0.5  # drawn in every mode: `random` keeps its scenes from before the option
    white_left = drawn_left if white_side == "random" else white_side == "left"
    for _ in range(500):
        cx, cy = rng.uniform(-0.05, 0.05), rng.uniform(-0.13, -0.07)
        xw = (-1 if white_left else 1) * rng.uniform(0.095, 0.12)
        xb = -np.sign(xw) * rng.uniform(0.095, 0.12)
        yw, yb = rng.uniform(0.03, 0.09), rng.uniform(0.03, 0.09)
        aw, ab = rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25)
        occ = _Occupancy()
        occ.add(("rect", xw, yw, TRAY_HALF[0], TRAY_HALF[1], aw))
        ok_b = occ.free(("rect", xb, yb, TRAY_HALF[0], TRAY_HALF[1], ab), margin=0.015)
        occ.add(("rect", xb, yb, TRAY_HALF[0], TRAY_HALF[1], ab))
        if ok_b and occ.free(("circle", cx, cy, 0.0), margin=0.075):
            break
    else:  # pragma: no cover
        raise RuntimeError("weight_sort: no collision-free layout found")
    mass = CUP_MASS_WEIGHTED if weight_class == "weighted" else CUP_MASS_EMPTY
    cup = SceneObject("red cup", "cup", 1, "manipulated",
                      {"type": "cylinder", "radius": CUP_RADIUS, "half_height": CUP_HALF_HEIGHT},
                      mass, (cx, cy, CUP_HALF_HEIGHT), rng.uniform(-math.pi, math.pi))
    tray_shape = {"type": "box", "half_extents": list(TRAY_HALF)}
    white = SceneObject("white tray", "tray_white", 2, "context", tray_shape, TRAY_MASS,
                        (xw, yw, TRAY_HALF[2]), aw)
    black = SceneObject("black tray", "tray_black", 3, "context", tray_shape, TRAY_MASS,
                        (xb, yb, TRAY_HALF[2]), ab)
    target = "black tray" if weight_class == "weighted" else "white tray"
    keepout = [("circle", cx, cy, 0.10)]
    for t in (white, black):
        keepout.append(("rect", t.pos[0], t.pos[1], TRAY_HALF[0] + 0.04, TRAY_HALF[1] + 0.04, t.yaw))
        keepout.append(_sight_keepout(t.pos[0], t.pos[1], 0.09))
    keepout += [_sight_keepout(cx, cy, 0.08), ("rect", 0.0, 0.0, 0.2, 0.05, 0.0)]
    return [cup, white, black], target, keepout


def hand_start_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Where the demonstrator's hand waits before the demonstration: up and back, in view."""
    pos = np.array([rng.uniform(-0.08, 0.08), rng.uniform(0.12, 0.20), rng.uniform(0.17, 0.22)])
    return pos, np.array(yaw_quat(rng.uniform(-0.3, 0.3)))


def build_scene(task: str, rng: np.random.Generator, cfg: SimConfig | None = None,
                gripper: str = "demonstrator", variant: str | None = None) -> Scene:
    """A randomised scene for ``task``. ``variant`` picks the weight class of weight_sort
    ("empty" | "weighted"; None draws it from rng). ``gripper`` picks the gripper builder."""
    cfg = cfg or SimConfig()
    if task not in TASKS:
        raise ValueError(f"unknown sim task {task!r}; known: {', '.join(TASKS)}")
    if gripper not in GRIPPERS:
        raise ValueError(f"unknown gripper {gripper!r}; known: {', '.join(GRIPPERS)}")
    extra: dict[str, Any] = {}
    if task == "stack":
        objects, place_on, keepout = _layout_stack(rng)
        prompts = Prompts("red cup", ("brown box",))
        objects_xml = _cup_xml(objects[0], 1.6) + _box_xml(objects[1], "mat_box", tape=True)
    else:
        if variant is None:
            variant = "weighted" if rng.random() < 0.5 else "empty"
        if variant not in ("empty", "weighted"):
            raise ValueError(f"weight_sort variant must be 'empty' or 'weighted', got {variant!r}")
        objects, place_on, keepout = _layout_weight_sort(rng, variant, cfg.weight_sort_white_side)
        prompts = Prompts("red cup", ("white tray", "black tray"))
        objects_xml = (_cup_xml(objects[0], 1.6 if variant == "empty" else 1.0)
                       + _box_xml(objects[1], "mat_tray_white") + _box_xml(objects[2], "mat_tray_black"))
        extra = {"weight_class": variant, "cup_mass_kg": objects[0].mass_kg}

    lo, hi = cfg.distractors
    n_distract = int(rng.integers(lo, hi + 1))
    distract_xml, distract_info = _distractors(rng, _Occupancy(), keepout, n_distract, cfg)
    start_pos, start_quat = hand_start_pose(rng)
    parts: GripperParts = GRIPPERS[gripper](rng, start_pos, start_quat)
    xml = _assemble(task, cfg, _room_assets(rng), _room_body(rng), objects_xml, distract_xml, parts)
    return Scene(task=task, xml=xml, objects=objects, prompts=prompts, place_on=place_on,
                 gripper=parts.spec, cameras=cfg.camera_names, extra=extra, distractors=distract_info)


def scene_xml(task: str, rng: np.random.Generator, cfg: SimConfig | None = None,
              gripper: str = "demonstrator", variant: str | None = None) -> str:
    """The MJCF string of ``build_scene`` (e.g. to open in ``python -m mujoco.viewer``)."""
    return build_scene(task, rng, cfg, gripper, variant).xml


def _assemble(task: str, cfg: SimConfig, room_assets: str, room_body: str, objects_xml: str,
              distract_xml: str, g: GripperParts) -> str:
    off = max(640, cfg.width, cfg.height)
    return f"""<mujoco model="ocra_{task}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{cfg.timestep:.6g}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <statistic extent="2" center="0 0 0.2"/>
  <visual>
    <global offwidth="{off}" offheight="{off}"/>
    <quality shadowsize="2048" offsamples="4"/>
    <headlight ambient=".28 .28 .28" diffuse=".32 .32 .32" specular="0 0 0"/>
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
