"""Pour: a hand-held teapot full of "water" (small spheres) is tipped over a cup.

Prompts: "brown teapot" (the manipulated object, held by its handle), context ["red cup"] (a
fixed cup, the pour's target; red, as Stack's: a white one in the shade of its own walls was
grey to the classical masks, no white blob at frame 0). The water is ``N_WATER`` light-blue
spheres: the cameras see them, but no prompt names them, so they are never in a mask
(classical: blue is no prompt's colour; truth: the segmentation labels only the scene's
objects). The scene draws where the teapot
stands and which way its spout points (within ``SPOUT_YAW_RAD`` of the world's +x or -x: across
the cameras' view, so the pot's body is beside the hand, not behind it, and its tilt turns in
the image plane), and where the cup stands: ahead of the spout, within ``CUP_BEARING_RAD`` of
its heading. The demonstrator (sim/pour_tilt.py) grasps the handle from above, lifts the pot clear
of the cup, turns it so the spout faces the cup and brings the spout's tip over the cup, tips
the pot 80-95 deg about the tip and a little more through the pour (the water runs out over the
spout's side), sets it upright, puts it back down where it stood and lets go (release rule
``hold`` on the robot: it keeps the pot).

The teapot is one free body whose frame is its handle's centre (the handle is the ``shape`` in
the truth attrs, what the pads touch; body, arms and spout are in ``shape["parts"]``): a 14 mm
upright round handle, two short arms to an open box of 4 mm walls (54 x 54 mm, 44 mm tall) on
the handle's +y side, and a spout channel (a floor and two low sides, 20 deg up) out of the top
of the far (+y) wall. It is one-sided, so its turn is observable. The water's spheres have three
slide joints each (no spin), no friction (``condim`` 1, ``priority`` so theirs wins), and
collide with everything: the cheap particle model of FACTS.md.

Judge (``judge``), at the end of the trial:

1. a safety stop, a collision (the gripper's non-pad parts pressing the pot or the cup) ->
   process failure;
2. the pot never carried (both pads on it, lifted) -> process failure (stall); carried, then
   falling from more than ``DROP_HEIGHT_M`` away from the cup -> process failure (drop);
3. the pot never tipped past ``TILT_MIN_DEG`` -> process failure (the tilt never came);
4. the runner's motion did not complete -> process failure (stall);
5. of the water that left the pot, at least ``IN_CUP_OF_POURED`` in the cup, and at least
   ``IN_CUP_OF_ALL`` of all of it -> success; else outcome failure (the pour missed the cup).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.formats import Prompts
from sim.clutter import Occupancy, _f, in_view, sight_keepout, yaw_quat
from sim.judge import DROP_HEIGHT_M, Trial, tool_start_failure
from sim.pour_tilt import PourTilt
from sim.scenes import Layout, SceneObject

PROMPTS = Prompts("brown teapot", ("red cup",))
DURATION_S = 10.5
ASSETS = """
    <material name="mat_pot" rgba=".55 .32 .13 1" specular="0.3" shininess="0.4"/>
    <material name="mat_pot_inside" rgba=".42 .24 .09 1" specular="0.1" shininess="0.1"/>
    <material name="mat_pour_cup" rgba=".78 .07 .06 1" specular="0.3" shininess="0.3"/>
    <material name="mat_water" rgba=".35 .62 .95 1" specular="0.6" shininess="0.8"/>"""

# The teapot, in its body frame (origin at the handle's centre, z up, the spout along +y).
HANDLE_RADIUS = 0.007
HANDLE_HALF = 0.042  # 84 mm handle; its top stands 53 mm over the rim, so a grasp finds it
WALL = 0.002  # half thickness of the base and walls (4 mm: the spheres do not tunnel through)
BODY_HALF = (0.027, 0.027, 0.022)  # the pot's outside: 54 x 54 mm, 44 mm tall
BODY_Y = 0.029 + BODY_HALF[1]  # the body's centre: 22 mm of arm past the handle's surface
BODY_BOTTOM = -0.055  # the handle's foot stands 13 mm over the table
BODY_Z = BODY_BOTTOM + BODY_HALF[2]
RIM_Z = BODY_BOTTOM + 2 * BODY_HALF[2]
SPOUT_PITCH = math.radians(20.0)
SPOUT_LEN = 0.03
SPOUT_WIDTH_HALF = 0.012
SPOUT_SIDE_HALF_HEIGHT = 0.004


def _along_spout(s: float, up: float = 0.0) -> tuple[float, float, float]:
    """A point ``s`` along the spout's floor from the far wall's top and ``up`` above it."""
    c, n = math.cos(SPOUT_PITCH), math.sin(SPOUT_PITCH)
    return (0.0, BODY_Y + BODY_HALF[1] + s * c - up * n, RIM_Z + s * n + up * c)


ARM_HALF = (0.005, 0.011, 0.004)
BX, BY, BZ = BODY_HALF
PARTS = [  # (name, half extents, centre, pitch about x)
    ("base", (BX, BY, WALL), (0.0, BODY_Y, BODY_BOTTOM + WALL), 0.0),
    ("near", (BX, WALL, BZ), (0.0, BODY_Y - BY + WALL, BODY_Z), 0.0),
    ("far", (BX, WALL, BZ), (0.0, BODY_Y + BY - WALL, BODY_Z), 0.0),
    ("left", (WALL, BY - 2 * WALL, BZ), (-(BX - WALL), BODY_Y, BODY_Z), 0.0),
    ("right", (WALL, BY - 2 * WALL, BZ), (BX - WALL, BODY_Y, BODY_Z), 0.0),
    ("arm_top", ARM_HALF, (0.0, HANDLE_RADIUS + ARM_HALF[1], -0.006), 0.0),
    ("arm_low", ARM_HALF, (0.0, HANDLE_RADIUS + ARM_HALF[1], -0.036), 0.0),
    ("spout", (SPOUT_WIDTH_HALF, SPOUT_LEN / 2, 0.0015), _along_spout(SPOUT_LEN / 2, -0.0015), SPOUT_PITCH),
    ("spout_l", (0.0015, SPOUT_LEN / 2, SPOUT_SIDE_HALF_HEIGHT),
     (-SPOUT_WIDTH_HALF, *_along_spout(SPOUT_LEN / 2, SPOUT_SIDE_HALF_HEIGHT)[1:]), SPOUT_PITCH),
    ("spout_r", (0.0015, SPOUT_LEN / 2, SPOUT_SIDE_HALF_HEIGHT),
     (SPOUT_WIDTH_HALF, *_along_spout(SPOUT_LEN / 2, SPOUT_SIDE_HALF_HEIGHT)[1:]), SPOUT_PITCH),
]
MASSES = {"handle": 0.012, "base": 0.014, "near": 0.008, "far": 0.008, "left": 0.008, "right": 0.008,
          "arm_top": 0.002, "arm_low": 0.002, "spout": 0.002, "spout_l": 0.001, "spout_r": 0.001}  # kg
POT_MASS = sum(MASSES.values())
SPOUT_TIP = np.array(_along_spout(SPOUT_LEN))  # the spout floor's far edge, body frame
# the pot's inside (body frame): where water counts as still in the pot
INSIDE_LO = np.array([-(BX - 2 * WALL), BODY_Y - BY + 2 * WALL, BODY_BOTTOM + 2 * WALL])
INSIDE_HI = np.array([BX - 2 * WALL, BODY_Y + BY - 2 * WALL, RIM_Z + 0.01])
BOTTOM_CORNERS = np.array([[sx * BX, BODY_Y + sy * BY, BODY_BOTTOM] for sx in (-1, 1) for sy in (-1, 1)])

# The water: 48 spheres, the pot over half full. They start at random in a column over the pot's
# base and fall in while the scene settles: a loose, disordered heap flows as the pot tips,
# where spheres stacked on a grid stay jammed against the far wall until past 90 deg
N_WATER = 48
WATER_RADIUS = 0.005
WATER_MASS = 0.0015
WATER_COLUMN_M = 0.075  # the column's height over the base
# a drag (N s/m, slide joints) and an overdamped contact (priority 1: the sphere's solref
# counts), so a sphere poured into the cup does not bounce out and skate off: water splashes
# little and does not slide across a table
WATER_DAMPING = 0.003

# The cup: a red disc with a ring of 16 wall segments, fixed to the table
CUP_RADIUS = 0.045
CUP_BASE_HALF = 0.003
CUP_WALL_HALF = (0.002, 0.009, 0.025)  # 4 mm thick, 50 mm high
CUP_SEGMENTS = 16
CUP_INNER = CUP_RADIUS - 2 * CUP_WALL_HALF[0]
CUP_TOP = 2 * CUP_BASE_HALF + 2 * CUP_WALL_HALF[2]  # above the table

# the spout's heading off the world's +x or -x. Pouring away from the cameras (along +y) put the
# handle, and the hand on it, in front of the pot: its cloud fell to 70 points at the grasp and
# the registration lost it (body-point error median 66 mm over 24 demonstrations)
SPOUT_YAW_RAD = math.radians(20.0)
CUP_BEARING_RAD = math.radians(25.0)  # the cup's bearing from the pot off the spout's heading
CUP_FROM_POT_M = (0.15, 0.20)  # the pot body's centre to the cup's axis

# judge thresholds
TILT_MIN_DEG = 45.0
IN_CUP_OF_POURED = 0.5
IN_CUP_OF_ALL = 0.2


def teapot_xml(obj: SceneObject, water: np.ndarray) -> str:
    """The teapot (one free body, its frame the handle's centre) and its water at ``water``."""
    parts = "".join(f"""
      <geom name="{obj.body}_{name}" type="box" size="{_f(*half)}" pos="{_f(*pos)}" euler="{_f(pitch, 0, 0)}"
            material="mat_pot" mass="{MASSES[name]}" friction="0.3 0.005 0.0001"/>"""
                    for name, half, pos, pitch in PARTS)
    inside = (f'<geom name="{obj.body}_inside" type="box" size="{_f(BX - 2 * WALL, BY - 2 * WALL, 0.0001)}" '
              f'pos="{_f(0, BODY_Y, BODY_BOTTOM + 2 * WALL + 0.0001)}" material="mat_pot_inside" '
              f'contype="0" conaffinity="0" mass="0"/>')
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}" quat="{_f(*yaw_quat(obj.yaw))}">
      <freejoint name="{obj.body}"/>
      <geom name="{obj.body}" type="cylinder" size="{_f(HANDLE_RADIUS, HANDLE_HALF)}"
            material="mat_pot" mass="{MASSES['handle']}" friction="0.9 0.005 0.0001"/>{parts}
      {inside}
    </body>{water_xml(water)}"""


def water_start(rng: np.random.Generator, obj: SceneObject) -> np.ndarray:
    """(N_WATER, 3) where the spheres start (world): at random, apart, in a column over the pot's
    inside."""
    lo = INSIDE_LO + WATER_RADIUS + 0.0005
    hi = np.array([INSIDE_HI[0], INSIDE_HI[1], INSIDE_LO[2] + WATER_COLUMN_M]) - WATER_RADIUS - 0.0005
    local: list[np.ndarray] = []
    while len(local) < N_WATER:
        p = rng.uniform(lo, hi)
        if all(np.linalg.norm(p - q) >= 2 * WATER_RADIUS + 0.0005 for q in local):
            local.append(p)
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(local) @ R.T + np.asarray(obj.pos, float)


def water_xml(water: np.ndarray) -> str:
    """The water: frictionless spheres with three slide joints each (no spin: cheaper)."""
    xy = (f'<joint type="slide" axis="1 0 0" damping="{WATER_DAMPING}"/>'
          f'<joint type="slide" axis="0 1 0" damping="{WATER_DAMPING}"/>')
    return "".join(f"""
    <body name="water{i}" pos="{_f(*p)}">
      {xy}
      <joint type="slide" axis="0 0 1" damping="{WATER_DAMPING}"/>
      <geom name="water{i}" type="sphere" size="{WATER_RADIUS:.6g}" mass="{WATER_MASS}" material="mat_water"
            condim="1" priority="1" solref="0.01 2"/>
    </body>""" for i, p in enumerate(water))


def cup_xml(obj: SceneObject) -> str:
    """The cup: a red disc with a ring of ``CUP_SEGMENTS`` wall boxes, fixed to the table."""
    wz = 2 * CUP_BASE_HALF + CUP_WALL_HALF[2] - CUP_BASE_HALF
    r = CUP_RADIUS - CUP_WALL_HALF[0]
    walls = "".join(f"""
      <geom name="{obj.body}_wall{i}" type="box" size="{_f(*CUP_WALL_HALF)}" material="mat_pour_cup"
            pos="{_f(r * math.cos(a), r * math.sin(a), wz)}" quat="{_f(*yaw_quat(a))}" friction="0.5 0.005 0.0001"/>"""
                    for i, a in enumerate(np.arange(CUP_SEGMENTS) * 2 * math.pi / CUP_SEGMENTS))
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}">
      <geom name="{obj.body}" type="cylinder" size="{_f(CUP_RADIUS, CUP_BASE_HALF)}" material="mat_pour_cup"
            friction="0.5 0.005 0.0001"/>{walls}
    </body>"""


def _rot(yaw: float, v) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _draw(rng: np.random.Generator, cfg) -> tuple[float, ...]:
    """The pot (handle xy, yaw) and the cup's xy: the cup ahead of the spout, all in view."""
    for _ in range(500):
        hx, hy = rng.uniform(-0.2, 0.2), rng.uniform(-0.12, 0.04)
        heading = (0.0 if rng.random() < 0.5 else math.pi) + rng.uniform(-SPOUT_YAW_RAD, SPOUT_YAW_RAD)
        yaw = heading - math.pi / 2  # the body's +y (the spout) along the heading
        body = np.array([hx, hy]) + _rot(yaw, (0.0, BODY_Y))
        bearing = math.pi / 2 + yaw + rng.uniform(-CUP_BEARING_RAD, CUP_BEARING_RAD)
        dist = rng.uniform(*CUP_FROM_POT_M)
        cx, cy = body[0] + dist * math.cos(bearing), body[1] + dist * math.sin(bearing)
        rim = [(cx + CUP_RADIUS * math.cos(t), cy + CUP_RADIUS * math.sin(t)) for t in np.linspace(0, 6.3, 8)]
        views = all(in_view(cfg, (*p, 0.0), margin=0.06) for p in [(hx, hy), *rim]) and in_view(
            cfg, (cx, cy, CUP_TOP + 0.15), margin=0.02)
        occ = Occupancy()
        occ.add(("rect", cx, cy, CUP_RADIUS, CUP_RADIUS, 0.0))
        if views and occ.free(("rect", *body, BX, BY, yaw), margin=0.03):
            return hx, hy, yaw, cx, cy
    raise RuntimeError("pour: no collision-free layout found")  # pragma: no cover


def scene(rng: np.random.Generator, cfg, variant: str | None = None) -> Layout:
    if variant is not None:
        raise ValueError(f"pour has no scene variants, got {variant!r}")
    hx, hy, yaw, cx, cy = _draw(rng, cfg)
    handle = {"type": "cylinder", "radius": HANDLE_RADIUS, "half_height": HANDLE_HALF,
              "parts": [{"type": "box", "half_extents": list(half), "pos": list(pos), "pitch_rad": pitch}
                        for _, half, pos, pitch in PARTS]}
    pot = SceneObject("brown teapot", "teapot", 1, "manipulated", handle, POT_MASS, (hx, hy, -BODY_BOTTOM), yaw)
    cup = SceneObject("red cup", "pour_cup", 2, "context",
                      {"type": "cylinder", "radius": CUP_RADIUS, "half_height": CUP_BASE_HALF,
                       "wall_inner_radius": CUP_INNER, "wall_height": 2 * CUP_WALL_HALF[2]},
                      0.0, (cx, cy, CUP_BASE_HALF), 0.0)
    body = np.array([hx, hy]) + _rot(yaw, (0.0, BODY_Y))
    keepout = [("rect", cx, cy, CUP_RADIUS + 0.05, CUP_RADIUS + 0.05, 0.0),
               ("rect", *body, BX + 0.06, BY + 0.08, yaw),
               ("rect", (body[0] + cx) / 2, (body[1] + cy) / 2, math.hypot(cx - body[0], cy - body[1]) / 2, 0.08,
                math.atan2(cy - body[1], cx - body[0])),
               sight_keepout(hx, hy, 0.08), sight_keepout(cx, cy, 0.07)]
    extra = {"spout_heading_rad": float(yaw + math.pi / 2), "water": N_WATER}
    xml = teapot_xml(pot, water_start(rng, pot)) + cup_xml(cup)
    return Layout([pot, cup], "red cup", keepout, xml, extra=extra,
                  enable_flags=("speculative",))


class TeapotPour(PourTilt):
    """The pour script (sim/pour_tilt.py) told where this pot's spout and bottom are."""

    spout_tip = SPOUT_TIP
    bottom_corners = BOTTOM_CORNERS
    support_top = CUP_TOP


demonstrator = TeapotPour


# --------------------------------------------------------------------------- judging


def water_positions(state) -> np.ndarray:
    """(N_WATER, 3) the spheres' centres (world) from ``state`` = (model, data)."""
    model, data = state
    ids = [model.body(f"water{i}").id for i in range(N_WATER)]
    return np.asarray(data.xpos[ids], float)


def water_state(scene, poses: np.ndarray, water: np.ndarray) -> tuple[int, int]:
    """How many spheres are still in the pot, and how many are in the cup."""
    T = poses[0]
    local = (water - T[:3, 3]) @ T[:3, :3]
    in_pot = np.all((local >= INSIDE_LO) & (local <= INSIDE_HI), axis=1)
    cup = poses[1][:3, 3]
    radial = np.linalg.norm(water[:, :2] - cup[:2], axis=1)
    height = water[:, 2] - (cup[2] + CUP_BASE_HALF)
    in_cup = (radial <= CUP_INNER) & (height >= 0.0) & (height <= 2 * CUP_WALL_HALF[2] + WATER_RADIUS)
    return int(np.sum(in_pot)), int(np.sum(in_cup & ~in_pot))


def observe(log, scene, poses: np.ndarray, t: float, state=None) -> None:
    """Record the water in the pot and in the cup (log.extra["water"]: [t, in pot, in cup])."""
    if state is None:
        return
    in_pot, in_cup = water_state(scene, poses, water_positions(state))
    log.extra.setdefault("water", []).append((float(t), in_pot, in_cup))


def poured(in_pot: int, in_cup: int) -> dict:
    """The pour's verdict from the end counts."""
    left = N_WATER - in_pot
    ok = left > 0 and in_cup >= IN_CUP_OF_POURED * left and in_cup >= IN_CUP_OF_ALL * N_WATER
    return {"success": bool(ok), "in_pot": in_pot, "in_cup": in_cup, "left_pot": left}


def outcome(scene, poses: np.ndarray, state=None) -> dict:
    """Whether the water ended in the cup (the demonstrations' ``demo_success``)."""
    if state is None:
        raise ValueError("pour: the outcome needs the simulator state (the water is not a scene object)")
    return poured(*water_state(scene, poses, water_positions(state)))


def judge(trial: Trial) -> dict:
    lg = trial.log
    samples = lg.extra.get("water", [])
    end = poured(samples[-1][1], samples[-1][2]) if samples else poured(N_WATER, 0)
    info = {"pour": end, "max_tilt_deg": lg.max_tilt_deg, "collision_n": lg.collision_n, "carried": lg.carried,
            "fell_from_m": lg.dropped_above_m, "stop_reason": trial.stop_reason, "completed": trial.completed}

    def out(outcome: str, reason: str) -> dict:
        return {"outcome": outcome, "reason": reason, **info}

    start = tool_start_failure(trial, "teapot")
    if start:
        return out("process_failure", start)
    if lg.dropped_above_m > DROP_HEIGHT_M:
        return out("process_failure", f"drop: the teapot fell from {lg.dropped_above_m * 100:.0f} cm")
    if lg.max_tilt_deg < TILT_MIN_DEG:
        return out("process_failure", f"the tilt never came (at most {lg.max_tilt_deg:.0f} deg, needs "
                                      f"{TILT_MIN_DEG:.0f})")
    if not trial.completed:
        return out("process_failure", "stall: the motion never completed")
    counts = f"{end['in_cup']} of the {end['left_pot']} spheres poured in the cup, {N_WATER} in all"
    if end["success"]:
        return out("success", counts)
    return out("outcome_failure", f"the pour missed the cup: {counts} (needs half the poured and "
                                  f"{IN_CUP_OF_ALL:.0%} of all)")
