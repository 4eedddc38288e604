"""Scoop: a hand-held scoop slides under a red ball on a white plate and lifts it.

Prompts: "brown scoop" (the manipulated object, held by its handle), context ["red ball"
(moved by the task: ``MOVABLE_CONTEXT``, so scooping it is not a collision), "white plate" (a
fixed disc with a low rim, the ball near the rim)]. The scene draws where the plate lies, the
scoop's direction (from the plate's centre through the ball, within about 18 deg of the
world's +y: away from the cameras, as one scoops at a table), and where the scoop stands: past the plate's
edge on the other side, its open side roughly towards the ball. The direction goes to the
scene's ``extra`` (meta.json) as ``scoop_dir_rad``. The demonstrator (sim/scoop_lift.py) grasps
the handle from above like the broom's, lifts, lowers the bowl flat onto the plate just behind
the ball, slides it under the ball up to the rim, lifts the ball about 10 cm while tipping the
bowl back, and holds it there (release rule ``hold``).

The scoop is one free body whose frame is its handle's centre (the handle is the ``shape`` in
the truth attrs, what the pads touch; the bowl is in ``shape["parts"]``). The bowl is a flat
2 mm base with 16 mm walls at the back and the sides, open at the front (the body's +y), the
handle standing upright over the back wall: a shallow spoon bowl of thin geoms that stands on
the table by itself. The ball climbs the 2 mm front lip when the base slides under it. Thin
geoms, so the scene enables MuJoCo's speculative contacts (FACTS.md).

Judge (``judge``), in order:

1. a safety stop, a collision (the gripper's non-pad parts pressing an object) -> process failure;
2. the scoop never carried (both pads on it, lifted) -> process failure (stall); carried, then
   out of the hand -> process failure (drop);
3. the ball pushed off the plate (its centre outside the plate's rim while it is not in the
   bowl) -> process failure;
4. the runner's motion did not complete -> process failure (stall);
5. the ball in the bowl, its bottom at least ``LIFT_MIN_M`` above the plate, through the trial's
   last ``LAST_S`` -> success; else outcome failure, naming where the ball was.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.formats import Prompts
from sim.clutter import Occupancy, _f, in_view, sight_keepout, yaw_quat
from sim.judge import DROP_HEIGHT_M, Trial, tool_start_failure
from sim.scenes import Layout, SceneObject
from sim.scoop_lift import ScoopLift

PROMPTS = Prompts("brown scoop", ("red ball", "white plate"))
DURATION_S = 7.0
MOVABLE_CONTEXT = ("red ball",)
# The broom's wood (sim/tasks/sweep.py): the classical masks key on the colour word
# (masks.classical.colours.brown), and no distractor, hand or gripper is brown.
ASSETS = """
    <material name="mat_scoop_handle" rgba=".60 .36 .16 1" specular="0.3" shininess="0.4"/>
    <material name="mat_scoop_bowl" rgba=".50 .29 .11 1" specular="0.2" shininess="0.2"/>
    <material name="mat_ball" rgba=".82 .08 .06 1" specular="0.4" shininess="0.5"/>
    <material name="mat_plate" rgba=".93 .93 .91 1" specular="0.3" shininess="0.3"/>"""

# The scoop, in its body frame (origin at the handle's centre, z up the handle, the bowl's open
# side along +y).
HANDLE_RADIUS = 0.006
HANDLE_HALF = 0.06  # 120 mm handle
WALL = 0.001  # half thickness of the base and walls (2 mm)
BOWL_HALF = (0.032, 0.032)  # the base: 64 x 64 mm
WALL_HALF_HEIGHT = 0.008  # 16 mm walls
BASE_Y = BOWL_HALF[1] - WALL  # the back wall sits under the handle
BASE_Z = -(HANDLE_HALF + 2 * WALL_HALF_HEIGHT + WALL)
BASE_BOTTOM = BASE_Z - WALL  # -0.078: the handle's centre stands this high
WALL_Z = BASE_Z + WALL + WALL_HALF_HEIGHT
PARTS = [  # (name, half extents, centre)
    ("base", (BOWL_HALF[0], BOWL_HALF[1], WALL), (0.0, BASE_Y, BASE_Z)),
    ("back", (BOWL_HALF[0], WALL, WALL_HALF_HEIGHT), (0.0, 0.0, WALL_Z)),
    ("left", (WALL, BOWL_HALF[1], WALL_HALF_HEIGHT), (-(BOWL_HALF[0] - WALL), BASE_Y, WALL_Z)),
    ("right", (WALL, BOWL_HALF[1], WALL_HALF_HEIGHT), (BOWL_HALF[0] - WALL, BASE_Y, WALL_Z)),
]
MASSES = {"handle": 0.015, "base": 0.02, "back": 0.005, "left": 0.005, "right": 0.005}  # kg
SCOOP_MASS = sum(MASSES.values())
BOWL_CENTRE = np.array([0.0, BASE_Y, BASE_Z])
# the base's bottom corners (body frame): how low the bowl is, whatever its tilt
BOWL_CORNERS = np.array([[sx * BOWL_HALF[0], BASE_Y + sy * BOWL_HALF[1], BASE_BOTTOM]
                         for sx in (-1, 1) for sy in (-1, 1)])
FRONT_DEPTH = BOWL_HALF[1]  # bowl centre to its open front edge

BALL_RADIUS = 0.0125  # 25 mm
BALL_MASS = 0.01
# The plate has a rim, as a dinner plate does: the ball, pushed against it, climbs the scoop's
# lip instead of rolling away ahead of it (on a flat plate a slow push only rolls it along).
PLATE_RADIUS = 0.09
PLATE_HALF_HEIGHT = 0.003  # 6 mm
RIM_HALF = (0.0015, 0.0125, 0.005)  # each rim segment: 3 mm thick, 10 mm high
RIM_SEGMENTS = 24
RIM_INNER = PLATE_RADIUS - 2 * RIM_HALF[0]
BALL_FROM_CENTRE_M = (0.045, 0.06)  # the ball lies this far from the plate's centre
SCOOP_BEYOND_PLATE_M = (0.06, 0.09)  # where the scoop stands, past the plate's edge
HEADING_NOISE_RAD = math.radians(30.0)  # the bowl's open side, off the ball's bearing
# The scoop pushes away from the person, as one scoops at a table: drawn within 60 deg of the
# world's +y (the cameras look along +y), of which the in-view checks keep about +-18 deg (the
# scoop stands behind the plate, nearer the image's edge). Drawn over the whole circle, 13
# training demonstrations gave a policy that lost the way (val, 0 of 10)
SCOOP_DIR_RAD = (math.pi / 2 - math.pi / 3, math.pi / 2 + math.pi / 3)

# judge thresholds
LIFT_MIN_M = 0.05  # the ball's bottom this far above the plate's top
LAST_S = 1.0  # ... through the trial's last second
IN_BOWL_MARGIN_M = 0.004  # the ball's centre this far past the walls' inner faces still counts


def scoop_xml(obj: SceneObject) -> str:
    """The scoop: a handle (cylinder) over a flat bowl of four thin boxes, one free body."""
    parts = "".join(f"""
      <geom name="{obj.body}_{name}" type="box" size="{_f(*half)}" pos="{_f(*pos)}"
            material="mat_scoop_bowl" mass="{MASSES[name]}" friction="0.2 0.005 0.0001"/>"""
                    for name, half, pos in PARTS)
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}" quat="{_f(*yaw_quat(obj.yaw))}">
      <freejoint name="{obj.body}"/>
      <geom name="{obj.body}" type="cylinder" size="{_f(HANDLE_RADIUS, HANDLE_HALF)}"
            material="mat_scoop_handle" mass="{MASSES['handle']}" friction="0.9 0.005 0.0001"/>{parts}
    </body>"""


def ball_xml(obj: SceneObject) -> str:
    """The ball: a free sphere with some rolling friction, so a touch does not send it rolling away."""
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}">
      <freejoint name="{obj.body}"/>
      <geom name="{obj.body}" type="sphere" size="{BALL_RADIUS:.6g}" material="mat_ball" mass="{BALL_MASS}"
            condim="6" friction="0.3 0.005 0.001"/>
    </body>"""


def plate_xml(obj: SceneObject) -> str:
    """The plate: a white disc with a low rim of ``RIM_SEGMENTS`` boxes, fixed to the table (no joint)."""
    top = PLATE_HALF_HEIGHT + RIM_HALF[2]
    rim = "".join(f"""
      <geom name="{obj.body}_rim{i}" type="box" size="{_f(*RIM_HALF)}" material="mat_plate"
            pos="{_f((PLATE_RADIUS - RIM_HALF[0]) * math.cos(a), (PLATE_RADIUS - RIM_HALF[0]) * math.sin(a), top)}"
            quat="{_f(*yaw_quat(a))}" friction="0.3 0.005 0.0001"/>"""
                  for i, a in enumerate(np.arange(RIM_SEGMENTS) * 2 * math.pi / RIM_SEGMENTS))
    return f"""
    <body name="{obj.body}" pos="{_f(*obj.pos)}">
      <geom name="{obj.body}" type="cylinder" size="{_f(PLATE_RADIUS, PLATE_HALF_HEIGHT)}" material="mat_plate"
            friction="0.6 0.005 0.0001"/>{rim}
    </body>"""


def bowl_xy(x: float, y: float, yaw: float) -> tuple[float, float]:
    """Where the bowl's centre stands for a scoop whose handle stands at (x, y), turned by ``yaw``."""
    return x - BASE_Y * math.sin(yaw), y + BASE_Y * math.cos(yaw)


def _draw(rng: np.random.Generator, cfg) -> tuple[float, ...]:
    """Plate, ball and scoop: the ball near the rim, the scoop beyond the plate's centre from it
    with its open side roughly towards it, all in view and clear of the plate."""
    for _ in range(500):
        px, py = rng.uniform(-0.10, 0.10), rng.uniform(-0.04, 0.10)
        phi = rng.uniform(*SCOOP_DIR_RAD)  # the scoop's direction: from the plate's centre through the ball
        rho = rng.uniform(*BALL_FROM_CENTRE_M)
        bx, by = px + rho * math.cos(phi), py + rho * math.sin(phi)
        dist = PLATE_RADIUS + rng.uniform(*SCOOP_BEYOND_PLATE_M)
        sx, sy = px - dist * math.cos(phi), py - dist * math.sin(phi)
        # the bowl's +y towards the ball, give or take: body yaw = heading - 90 deg
        syaw = phi - math.pi / 2 + rng.uniform(-HEADING_NOISE_RAD, HEADING_NOISE_RAD)
        rim = [(px + PLATE_RADIUS * math.cos(t), py + PLATE_RADIUS * math.sin(t)) for t in np.linspace(0, 6.3, 8)]
        views = all(in_view(cfg, (*p, 0.0), margin=0.06) for p in [(sx, sy), *rim])
        occ = Occupancy()
        occ.add(("rect", px, py, PLATE_RADIUS, PLATE_RADIUS, 0.0))
        bx0, by0 = bowl_xy(sx, sy, syaw)
        if views and occ.free(("rect", bx0, by0, BOWL_HALF[0], BOWL_HALF[1], syaw), margin=0.02):
            return px, py, bx, by, phi, sx, sy, syaw
    raise RuntimeError("scoop: no collision-free layout found")  # pragma: no cover


def scene(rng: np.random.Generator, cfg, variant: str | None = None) -> Layout:
    if variant is not None:
        raise ValueError(f"scoop has no scene variants, got {variant!r}")
    px, py, bx, by, phi, sx, sy, syaw = _draw(rng, cfg)
    handle = {"type": "cylinder", "radius": HANDLE_RADIUS, "half_height": HANDLE_HALF,
              "parts": [{"type": "box", "half_extents": list(half), "pos": list(pos)} for _, half, pos in PARTS]}
    scoop = SceneObject("brown scoop", "scoop", 1, "manipulated", handle, SCOOP_MASS, (sx, sy, -BASE_BOTTOM), syaw)
    plate_top = 2 * PLATE_HALF_HEIGHT
    ball = SceneObject("red ball", "ball", 2, "context", {"type": "sphere", "radius": BALL_RADIUS}, BALL_MASS,
                       (bx, by, plate_top + BALL_RADIUS), 0.0)
    plate = SceneObject("white plate", "plate", 3, "context",
                        {"type": "cylinder", "radius": PLATE_RADIUS, "half_height": PLATE_HALF_HEIGHT,
                         "rim_inner_radius": RIM_INNER, "rim_height": 2 * RIM_HALF[2]},
                        0.0, (px, py, PLATE_HALF_HEIGHT), 0.0)
    keepout = [("rect", px, py, PLATE_RADIUS + 0.04, PLATE_RADIUS + 0.04, 0.0),
               ("rect", *bowl_xy(sx, sy, syaw), BOWL_HALF[0] + 0.06, BOWL_HALF[1] + 0.06, syaw),
               ("rect", (sx + bx) / 2, (sy + by) / 2, math.hypot(bx - sx, by - sy) / 2, 0.07, phi),
               sight_keepout(bx, by, 0.06), sight_keepout(sx, sy, 0.08)]
    xml = scoop_xml(scoop) + ball_xml(ball) + plate_xml(plate)
    return Layout([scoop, ball, plate], "red ball", keepout, xml,
                  extra={"scoop_dir_rad": float(phi)}, enable_flags=("speculative",))


class BowlScoop(ScoopLift):
    """The scoop-lift script (sim/scoop_lift.py) told where this scoop's bowl is."""

    bowl_centre = BOWL_CENTRE
    bowl_corners = BOWL_CORNERS
    front_depth = FRONT_DEPTH
    support = "white plate"


demonstrator = BowlScoop


# --------------------------------------------------------------------------- judging


def ball_in_bowl(T_scoop: np.ndarray, ball_pos: np.ndarray) -> bool:
    """Whether the ball's centre lies inside the bowl: between its walls, over its base."""
    local = T_scoop[:3, :3].T @ (np.asarray(ball_pos, float) - T_scoop[:3, 3])
    inner_x = BOWL_HALF[0] - 2 * WALL + IN_BOWL_MARGIN_M
    y0, y1 = WALL - IN_BOWL_MARGIN_M, BASE_Y + BOWL_HALF[1] + IN_BOWL_MARGIN_M
    z0 = BASE_Z + WALL + BALL_RADIUS - IN_BOWL_MARGIN_M
    return bool(abs(local[0]) <= inner_x and y0 <= local[1] <= y1 and z0 <= local[2] <= z0 + 0.02)


def ball_state(scene, poses: np.ndarray) -> tuple[float, bool, float]:
    """The ball's bottom above the plate's top, whether it is in the bowl, and how far its
    centre is from the plate's axis (xy)."""
    plate = scene.objects[2]
    ball = poses[1][:3, 3]
    plate_top = poses[2][2, 3] + plate.shape["half_height"]
    off_axis = float(np.linalg.norm(ball[:2] - poses[2][:2, 3]))
    return float(ball[2] - BALL_RADIUS - plate_top), ball_in_bowl(poses[0], ball), off_axis


def observe(log, scene, poses: np.ndarray, t: float) -> None:
    """Record the ball's height, whether it is in the bowl and its distance from the plate's
    axis (log.extra["ball"]: [t, height, in bowl, off axis])."""
    height, inside, off_axis = ball_state(scene, poses)
    log.extra.setdefault("ball", []).append((float(t), height, inside, off_axis))


def lifted_in_bowl(samples: list) -> dict:
    """Whether the ball sat in the bowl at least ``LIFT_MIN_M`` up through the last ``LAST_S``."""
    if not samples:
        return {"success": False, "held_s": 0.0, "min_height_m": None}
    t_end = samples[-1][0]
    last = [s for s in samples if s[0] >= t_end - LAST_S + 1e-9]
    ok = all(s[2] and s[1] >= LIFT_MIN_M for s in last) and t_end - samples[0][0] >= LAST_S
    held = 0.0
    for s in reversed(samples):  # how long, back from the end, it has been held up in the bowl
        if not (s[2] and s[1] >= LIFT_MIN_M):
            break
        held = t_end - s[0]
    return {"success": bool(ok), "held_s": float(held), "min_height_m": float(min(s[1] for s in last))}


def outcome(scene, poses: np.ndarray) -> dict:
    """Whether the final poses fulfil the task (the demonstrations' ``demo_success``)."""
    height, inside, _ = ball_state(scene, poses)
    return {"success": bool(inside and height >= LIFT_MIN_M), "in_bowl": inside, "height_m": height}


def judge(trial: Trial) -> dict:
    lg = trial.log
    samples = lg.extra.get("ball", [])
    lifted = lifted_in_bowl(samples)
    off_plate = any(not s[2] and s[3] > PLATE_RADIUS for s in samples)
    info = {"lifted": lifted, "collision_n": lg.collision_n, "carried": lg.carried, "still_held": trial.still_held,
            "ball_off_plate": off_plate, "stop_reason": trial.stop_reason, "completed": trial.completed,
            "ball_max_height_m": max((s[1] for s in samples), default=None)}

    def out(outcome: str, reason: str) -> dict:
        return {"outcome": outcome, "reason": reason, **info}

    start = tool_start_failure(trial, "scoop")
    if start:
        return out("process_failure", start)
    if not trial.still_held or lg.held_then_free_above_m > DROP_HEIGHT_M:
        return out("process_failure", "drop: the scoop left the hand")
    if off_plate:
        return out("process_failure", "the ball was pushed off the plate")
    if not trial.completed:
        return out("process_failure", "stall: the motion never completed")
    if lifted["success"]:
        return out("success", f"the ball held in the bowl {lifted['min_height_m'] * 100:.0f} cm or more above "
                              f"the plate for the last {LAST_S:.0f} s")
    end = samples[-1] if samples else None
    where = "not in the bowl" if end is None or not end[2] else f"in the bowl {end[1] * 100:.1f} cm above the plate"
    return out("outcome_failure", f"at the end the ball was {where} (needs >= {LIFT_MIN_M * 100:.0f} cm, in the "
                                  f"bowl, through the last {LAST_S:.0f} s)")
