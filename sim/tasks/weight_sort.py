"""Weight Sort: an identical-looking red cup, empty (50 g) or weighted (300 g), goes onto the
white tray when empty and the black tray when weighted.

Prompts: "red cup", context ["white tray", "black tray"]. The variant is the weight class:
episode (or trial seed) n gets ``WEIGHT_CLASSES[n % 2]``. ``simulate.weight_sort_white_side``
keeps the white tray on the left, the right, or draws its side per scene. The demonstrator is
the shared pick-carry-place script; success is the cup upright on its tray, released.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.formats import Prompts
from sim.clutter import Occupancy, sight_keepout
from sim.judge import Trial, judge_pick_place
from sim.pick_carry_place import PickCarryPlace
from sim.scenes import (CUP_HALF_HEIGHT, CUP_MASS_EMPTY, CUP_MASS_WEIGHTED, CUP_RADIUS, Layout, SceneObject, box_xml,
                        cup_xml)

PROMPTS = Prompts("red cup", ("white tray", "black tray"))
DURATION_S = 5.0
WEIGHT_CLASSES = ("empty", "weighted")  # the variant of episode / trial seed n: n % 2

TRAY_HALF = (0.07, 0.065, 0.005)  # 140 x 130 x 10 mm mats
TRAY_MASS = 0.25


def episode_variant(n: int) -> str:
    return WEIGHT_CLASSES[n % 2]


def _trays(rng: np.random.Generator, white_side: str) -> tuple[float, ...]:
    drawn_left = rng.random() < 0.5  # drawn in every mode: `random` keeps its scenes from before the option
    white_left = drawn_left if white_side == "random" else white_side == "left"
    for _ in range(500):
        cx, cy = rng.uniform(-0.05, 0.05), rng.uniform(-0.13, -0.07)
        xw = (-1 if white_left else 1) * rng.uniform(0.095, 0.12)
        xb = -np.sign(xw) * rng.uniform(0.095, 0.12)
        yw, yb = rng.uniform(0.03, 0.09), rng.uniform(0.03, 0.09)
        aw, ab = rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25)
        occ = Occupancy()
        occ.add(("rect", xw, yw, TRAY_HALF[0], TRAY_HALF[1], aw))
        ok_b = occ.free(("rect", xb, yb, TRAY_HALF[0], TRAY_HALF[1], ab), margin=0.015)
        occ.add(("rect", xb, yb, TRAY_HALF[0], TRAY_HALF[1], ab))
        if ok_b and occ.free(("circle", cx, cy, 0.0), margin=0.075):
            return cx, cy, xw, yw, aw, xb, yb, ab
    raise RuntimeError("weight_sort: no collision-free layout found")  # pragma: no cover


def scene(rng: np.random.Generator, cfg, variant: str | None = None) -> Layout:
    if variant is None:
        variant = "weighted" if rng.random() < 0.5 else "empty"
    if variant not in WEIGHT_CLASSES:
        raise ValueError(f"weight_sort variant must be 'empty' or 'weighted', got {variant!r}")
    cx, cy, xw, yw, aw, xb, yb, ab = _trays(rng, cfg.weight_sort_white_side)
    mass = CUP_MASS_WEIGHTED if variant == "weighted" else CUP_MASS_EMPTY
    cup = SceneObject("red cup", "cup", 1, "manipulated",
                      {"type": "cylinder", "radius": CUP_RADIUS, "half_height": CUP_HALF_HEIGHT},
                      mass, (cx, cy, CUP_HALF_HEIGHT), rng.uniform(-math.pi, math.pi))
    tray_shape = {"type": "box", "half_extents": list(TRAY_HALF)}
    white = SceneObject("white tray", "tray_white", 2, "context", tray_shape, TRAY_MASS,
                        (xw, yw, TRAY_HALF[2]), aw)
    black = SceneObject("black tray", "tray_black", 3, "context", tray_shape, TRAY_MASS,
                        (xb, yb, TRAY_HALF[2]), ab)
    target = "black tray" if variant == "weighted" else "white tray"
    keepout = [("circle", cx, cy, 0.10)]
    for t in (white, black):
        keepout.append(("rect", t.pos[0], t.pos[1], TRAY_HALF[0] + 0.04, TRAY_HALF[1] + 0.04, t.yaw))
        keepout.append(sight_keepout(t.pos[0], t.pos[1], 0.09))
    keepout += [sight_keepout(cx, cy, 0.08), ("rect", 0.0, 0.0, 0.2, 0.05, 0.0)]
    # a weight at the bottom of the cup is closer to a solid cylinder's inertia
    xml = (cup_xml(cup, 1.6 if variant == "empty" else 1.0)
           + box_xml(white, "mat_tray_white") + box_xml(black, "mat_tray_black"))
    return Layout([cup, white, black], target, keepout, xml,
                  extra={"weight_class": variant, "cup_mass_kg": mass})


demonstrator = PickCarryPlace


def judge(trial: Trial) -> dict:
    return judge_pick_place(trial)
