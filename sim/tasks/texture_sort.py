"""Texture Sort: two red prisms of one size, one hexagonal and one octagonal, go to their sides
of a sorting tray: the hexagonal one onto the white side (left), the octagonal one onto the
black side (right). Only touch tells them apart.

Both prisms are 30 mm across flats and 60 mm tall, the same red, and stand in a row in front of
the tray, a face turned to the gripper's closing axis (a fixture's orientation: the fingers close
on two flats, and the pads' imprint is a face's width, 17.3 mm on the hexagon, 12.4 mm on the
octagon). Seen by the cameras, 2 mm of their corners separate them: about a pixel at 224 px.

A trial is both picks, front prism first: the prompts name the prisms by place ("front red
prism" is the one nearest the cameras, pipeline.masks.base.SPATIAL_WORDS), so once the front one
is sorted onto the tray behind, the other is the front one. ``PICKS = 2`` tells the runner
(tasks.<task>.picks) and the judge. Each demonstration is one pick: the first (both prisms in
the row) or the second (the other prism already on its side), so the demonstrations show every
situation a trial passes through; a trial always starts at the first
(``trial_variant``).

Variants: "<front shape>/<pick>", e.g. "hex/first"; episode n is ``VARIANTS[n % 4]``.
Success (a trial): both prisms upright on their sides, released. A demonstration: its prism on
its side.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from pipeline.formats import Prompts
from sim.clutter import Occupancy, _f, sight_keepout, yaw_quat
from sim.judge import LIFTED_M, Trial, judge_pick_place, resting_on
from sim.pick_carry_place import PickCarryPlace
from sim.scenes import Layout, SceneObject, box_xml

PROMPTS = Prompts("front red prism", ("white tray", "black tray", "back red prism"))
DURATION_S = 5.0
PICKS = 2
MOVABLE_CONTEXT = ("back red prism",)  # the second pick's prism

SHAPES = {"hex": 6, "oct": 8}
SIDE = {"hex": "white tray", "oct": "black tray"}  # where each shape goes
VARIANTS = ("hex/first", "oct/first", "hex/second", "oct/second")
ACROSS_FLATS = 0.030
HALF_HEIGHT = 0.030
PRISM_MASS = 0.08
TRAY_HALF = (0.07, 0.065, 0.005)
TRAY_MASS = 0.25
YAW_JITTER = math.radians(4.0)  # the row's orientation error; the grasp still meets two flats
GRASP_YAW_NOISE = math.radians(2.0)
CARRY_ABOVE_M = 0.05


def _mesh(name: str, sides: int) -> str:
    r = ACROSS_FLATS / 2 / math.cos(math.pi / sides)  # circumradius; a face normal along +x
    ang = [2 * math.pi * (k + 0.5) / sides for k in range(sides)]
    verts = [(r * math.cos(a), r * math.sin(a), z) for z in (-HALF_HEIGHT, HALF_HEIGHT) for a in ang]
    return f'\n    <mesh name="{name}" vertex="{" ".join(_f(*v) for v in verts)}"/>'


ASSETS = _mesh("mesh_prism_hex", 6) + _mesh("mesh_prism_oct", 8) + """
    <material name="mat_prism" rgba=".78 .07 .06 1" specular="0.5" shininess="0.6"/>"""


def episode_variant(n: int) -> str:
    return VARIANTS[n % len(VARIANTS)]


def trial_variant(n: int) -> str:
    """A trial starts with both prisms in the row: the front one's shape alternates."""
    return VARIANTS[n % 2]


def prism_shape(kind: str) -> dict:
    return {"type": "prism", "sides": SHAPES[kind], "across_flats": ACROSS_FLATS, "half_height": HALF_HEIGHT}


def prism_xml(obj: SceneObject, kind: str) -> str:
    m, af, hh = obj.mass_kg, ACROSS_FLATS, HALF_HEIGHT
    ixx, izz = m * (3 * (af / 2) ** 2 + 4 * hh * hh) / 12, m * (af / 2) ** 2 / 2  # about a cylinder's
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}" quat="{_f(*yaw_quat(obj.yaw))}">
      <freejoint name="{obj.body}"/>
      <inertial pos="0 0 0" mass="{m:.6g}" diaginertia="{_f(ixx, ixx, izz)}"/>
      <geom name="{obj.body}" type="mesh" mesh="mesh_prism_{kind}" material="mat_prism" friction="0.8 0.005 0.0001"/>
    </body>"""


def _parse(variant: str) -> tuple[str, str]:
    if variant not in VARIANTS:
        raise ValueError(f"texture_sort variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    front, pick = variant.split("/")
    return front, pick


def _layout(rng: np.random.Generator) -> tuple[tuple[float, float], tuple[float, float], tuple, tuple]:
    """The row (front and back prism) and the tray's two sides (x, y, yaw), collision-free."""
    for _ in range(500):
        # the row: apart enough that neither prism hides the other from a camera (one colour),
        # and clear of the rays past a sorted prism on the tray
        xf, yf = rng.uniform(-0.04, 0.04), rng.uniform(-0.19, -0.16)
        xb = float(np.clip(xf + rng.choice([-1, 1]) * rng.uniform(0.07, 0.09), -0.10, 0.10))
        yb = rng.uniform(-0.075, -0.055)
        xw, yw, aw = -rng.uniform(0.11, 0.13), rng.uniform(0.07, 0.10), rng.uniform(-0.2, 0.2)
        xk, yk, ak = rng.uniform(0.11, 0.13), rng.uniform(0.07, 0.10), rng.uniform(-0.2, 0.2)
        occ = Occupancy()
        occ.add(("rect", xw, yw, TRAY_HALF[0], TRAY_HALF[1], aw))
        ok = occ.free(("rect", xk, yk, TRAY_HALF[0], TRAY_HALF[1], ak), margin=0.015)
        occ.add(("rect", xk, yk, TRAY_HALF[0], TRAY_HALF[1], ak))
        if ok and abs(xb - xf) >= 0.065 and occ.free(("circle", xb, yb, 0.02), margin=0.03):
            return (xf, yf), (xb, yb), (xw, yw, aw), (xk, yk, ak)
    raise RuntimeError("texture_sort: no collision-free layout found")  # pragma: no cover


def _on_tray(rng: np.random.Generator, tray: tuple) -> tuple[float, float, float]:
    """A prism already sorted: somewhere on its side of the tray, as a place leaves it."""
    x, y, a = tray
    lx, ly = rng.uniform(-0.025, 0.025), rng.uniform(-0.015, 0.025)
    c, s = math.cos(a), math.sin(a)
    return x + c * lx - s * ly, y + s * lx + c * ly, 2 * TRAY_HALF[2] + HALF_HEIGHT


def scene(rng: np.random.Generator, cfg, variant: str | None = None) -> Layout:
    if variant is None:
        variant = VARIANTS[int(rng.integers(2))]
    front, pick = _parse(variant)
    back = "oct" if front == "hex" else "hex"
    (xf, yf), (xb, yb), white_t, black_t = _layout(rng)
    yaw_f, yaw_b = rng.uniform(-YAW_JITTER, YAW_JITTER), rng.uniform(-YAW_JITTER, YAW_JITTER)
    sorted_pos = _on_tray(rng, white_t if SIDE[back] == "white tray" else black_t)
    if pick == "second":  # the first prism is on its side; the other stands where the back one stood
        (xf, yf), back_pos, yaw_b = (xb, yb), sorted_pos, yaw_b + rng.uniform(-0.2, 0.2)
    else:
        back_pos = (xb, yb, HALF_HEIGHT)
    tray_shape = {"type": "box", "half_extents": list(TRAY_HALF)}
    p_front = SceneObject("front red prism", "prism_front", 1, "manipulated", prism_shape(front), PRISM_MASS,
                          (xf, yf, HALF_HEIGHT), yaw_f)
    white = SceneObject("white tray", "tray_white", 2, "context", tray_shape, TRAY_MASS,
                        (white_t[0], white_t[1], TRAY_HALF[2]), white_t[2])
    black = SceneObject("black tray", "tray_black", 3, "context", tray_shape, TRAY_MASS,
                        (black_t[0], black_t[1], TRAY_HALF[2]), black_t[2])
    p_back = SceneObject("back red prism", "prism_back", 4, "context", prism_shape(back), PRISM_MASS,
                         tuple(back_pos), yaw_b)
    keepout = [("circle", xf, yf, 0.10), ("circle", back_pos[0], back_pos[1], 0.06),
               sight_keepout(xf, yf, 0.08), sight_keepout(back_pos[0], back_pos[1], 0.06),
               ("rect", 0.0, 0.0, 0.2, 0.05, 0.0)]
    for t in (white, black):
        keepout.append(("rect", t.pos[0], t.pos[1], TRAY_HALF[0] + 0.04, TRAY_HALF[1] + 0.04, t.yaw))
        keepout.append(sight_keepout(t.pos[0], t.pos[1], 0.09))
    xml = (prism_xml(p_front, front) + prism_xml(p_back, back)
           + box_xml(white, "mat_tray_white") + box_xml(black, "mat_tray_black"))
    targets = {"front red prism": SIDE[front], "back red prism": SIDE[back]}
    return Layout([p_front, white, black, p_back], SIDE[front], keepout, xml,
                  extra={"shapes": {"front red prism": front, "back red prism": back}, "pick": pick,
                         "targets": targets})


class PrismPickCarryPlace(PickCarryPlace):
    """Pick-carry-place closing on two flats (the hand's yaw turned to the nearest face pair of
    the prism) and carrying over the other prism, not only over the tray."""

    def _draw_style(self, rng, cfg, duration):
        style = super()._draw_style(rng, cfg, duration)
        obj = self.scene.manipulated
        spacing = 2 * math.pi / obj.shape["sides"]
        k = round((style.yaw_grasp - obj.yaw) / spacing)
        yaw = obj.yaw + k * spacing + float(rng.normal(0.0, GRASP_YAW_NOISE))
        return replace(style, yaw_grasp=float(yaw))

    def _carry_over_top(self) -> float:
        # CARRY_ABOVE_M over the other prism: seen from the cameras the carried prism then passes
        # above the other one in the image, not across it (look-alikes that merge into one blob
        # swap their tracks)
        return max(o.pos[2] + o.top_z_offset for o in self.scene.objects[1:]) + CARRY_ABOVE_M


demonstrator = PrismPickCarryPlace


def _both_sorted(trial: Trial) -> dict:
    """A trial's verdict: both prisms on their sides (each judged as the manipulated one)."""
    scene, final = trial.scene, trial.final_poses
    targets = scene.extra["targets"]
    names = [o.name for o in scene.objects]
    verdict = judge_pick_place(trial)  # the first pick: safety stops, collisions, its drop
    per_prism = {}
    for name in targets:
        k = names.index(name)
        order = [k] + [i for i in range(len(names)) if i != k]
        view = replace(scene, objects=[scene.objects[i] for i in order], place_on=targets[name])
        per_prism[name] = resting_on(view, final[order])
    verdict["prisms"] = {n: {"shape": scene.extra["shapes"][n], **v} for n, v in per_prism.items()}
    verdict["back_max_lift_m"] = float(trial.log.extra.get("back_max_lift_m", 0.0))
    if verdict["outcome"] == "process_failure" and not verdict["reason"].startswith("stall"):
        return verdict
    if not trial.released:
        return {**verdict, "outcome": "process_failure",
                "reason": "stall: the robot did not release both prisms"}
    wrong = [n for n, v in per_prism.items() if not v["success"]]
    if not wrong:
        return {**verdict, "outcome": "success", "reason": "both prisms upright on their sides"}
    if verdict["back_max_lift_m"] < LIFTED_M and not per_prism["back red prism"]["success"]:
        return {**verdict, "outcome": "process_failure", "reason": "stall: the second prism was never lifted"}
    n = wrong[0]
    other = [t for t in ("white tray", "black tray") if t != targets[n]][0]
    view = replace(scene, objects=[scene.objects[names.index(n)]] + [o for o in scene.objects if o.name != n])
    on_other = resting_on(view, final[[names.index(n)] + [i for i, o in enumerate(names) if o != n]], other)
    where = f"on the {other}, not the {targets[n]}" if on_other["success"] else f"off the {targets[n]}"
    return {**verdict, "outcome": "outcome_failure",
            "reason": f"the {scene.extra['shapes'][n]} prism ({n}) ended {where}"}


def observe(log, scene, object_poses, t) -> None:
    """The second pick's prism: how high it was lifted (the first pick's is the log's own)."""
    k = [o.name for o in scene.objects].index("back red prism")
    start = scene.objects[k].pos[2]
    lift = float(object_poses[k][2, 3] - start)
    log.extra["back_max_lift_m"] = max(float(log.extra.get("back_max_lift_m", 0.0)), lift)


def judge(trial: Trial) -> dict:
    if trial.picks == 1:  # a demonstration: one pick, its prism on its side
        return judge_pick_place(trial)
    return _both_sorted(trial)
