"""Stack: a red plastic cup is carried onto a brown cardboard box.

Prompts: "red cup", context ["brown box"]. The cup starts left or right of the box (drawn per
scene) with the open fingers' reach clear of it; the demonstrator is the shared
pick-carry-place script (sim/pick_carry_place.py); success is the cup upright on the box's top,
released (sim/judge.py).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.formats import Prompts
from sim.clutter import Occupancy, sight_keepout
from sim.judge import Trial, judge_pick_place
from sim.pick_carry_place import PickCarryPlace
from sim.scenes import CUP_HALF_HEIGHT, CUP_MASS_EMPTY, CUP_RADIUS, Layout, SceneObject, box_xml, cup_xml

PROMPTS = Prompts("red cup", ("brown box",))
DURATION_S = 4.5

BOX_HALF = (0.055, 0.05, 0.04)  # 110 x 100 x 80 mm
BOX_MASS = 0.4
CUP_INERTIA_SCALE = 1.6  # an empty thin-walled cup (sim.scenes.cup_xml)


def cup_beside_box(rng: np.random.Generator, box_half) -> tuple[float, float, float, float, float]:
    """(cup x, cup y, box x, box y, box yaw): the cup left or right of the box (drawn), the open
    fingers' reach clear of it (Stack's layout; Fragile Cup's too)."""
    side = 1.0 if rng.random() < 0.5 else -1.0  # cup on the left (side=1) or the right
    for _ in range(500):
        mid, dx = rng.uniform(-0.025, 0.025), rng.uniform(0.14, 0.21)
        cx, cy = mid - side * dx / 2, rng.uniform(-0.10, 0.06)
        bx, by = mid + side * dx / 2, rng.uniform(-0.06, 0.08)
        byaw = rng.uniform(-0.5, 0.5)
        occ = Occupancy()
        occ.add(("rect", bx, by, box_half[0], box_half[1], byaw))
        # the open fingers reach ~58 mm from the cup axis: keep 75 mm to the box
        if occ.free(("circle", cx, cy, 0.0), margin=0.075):
            return cx, cy, bx, by, byaw
    raise RuntimeError("no collision-free cup-and-box layout found")  # pragma: no cover


def cup_and_box_keepout(cx: float, cy: float, box: SceneObject) -> list[tuple]:
    """What clutter must keep clear of: the cup, the box, the way between and their sight lines."""
    bx, by, _ = box.pos
    hx, hy, _ = box.shape["half_extents"]
    return [("circle", cx, cy, 0.10), ("rect", bx, by, hx + 0.05, hy + 0.05, box.yaw),
            ("rect", (cx + bx) / 2, (cy + by) / 2, abs(bx - cx) / 2, 0.06, 0.0),
            sight_keepout(cx, cy, 0.08), sight_keepout(bx, by, 0.11)]


def cup_and_box_scene(rng: np.random.Generator, prompts: Prompts, cup_mass: float, box_half, box_mass: float,
                      box_material: str, tape: bool = False, extra: dict | None = None) -> Layout:
    """A cup (``prompts.manipulated``) beside a box (its one context prompt), to be carried
    onto it: Stack's scene, and Fragile Cup's with a lighter cup and a lower box."""
    box_name = prompts.context[0]
    cx, cy, bx, by, byaw = cup_beside_box(rng, box_half)
    cup = SceneObject(prompts.manipulated, "cup", 1, "manipulated",
                      {"type": "cylinder", "radius": CUP_RADIUS, "half_height": CUP_HALF_HEIGHT},
                      cup_mass, (cx, cy, CUP_HALF_HEIGHT), rng.uniform(-math.pi, math.pi))
    box = SceneObject(box_name, "box", 2, "context",
                      {"type": "box", "half_extents": list(box_half)}, box_mass, (bx, by, box_half[2]), byaw)
    xml = cup_xml(cup, CUP_INERTIA_SCALE) + box_xml(box, box_material, tape=tape)
    return Layout([cup, box], box_name, cup_and_box_keepout(cx, cy, box), xml, extra=dict(extra or {}))


def scene(rng: np.random.Generator, cfg, variant: str | None = None) -> Layout:
    if variant is not None:
        raise ValueError(f"stack has no scene variants, got {variant!r}")
    return cup_and_box_scene(rng, PROMPTS, CUP_MASS_EMPTY, BOX_HALF, BOX_MASS, "mat_box", tape=True)


demonstrator = PickCarryPlace


def judge(trial: Trial) -> dict:
    return judge_pick_place(trial)
