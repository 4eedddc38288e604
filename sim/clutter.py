"""Clutter on the table: distractor objects in colours no prompt uses, placed by rejection
sampling on an occupancy grid of the table top (``Occupancy``), outside the task objects'
keep-outs and their lines of sight (``sight_keepout``), and inside every camera's view
(``in_view``). Also the MJCF helpers the scene builders share (``_f``, ``yaw_quat``,
``look_xyaxes``) and the table's extent the grid covers.
"""

from __future__ import annotations

import colorsys
import math

import numpy as np

from sim.config import SimConfig

TABLE_HALF = (0.55, 0.42, 0.015)
TABLE_CENTRE_Y = 0.05
FLOOR_Z = -0.75

# Distractor palette: nothing red, brown, white or black (the task objects' colour words).
DISTRACTOR_COLOURS = {
    "blue": (0.14, 0.33, 0.78), "green": (0.18, 0.58, 0.24), "yellow": (0.92, 0.80, 0.14),
    "purple": (0.50, 0.26, 0.66), "teal": (0.08, 0.58, 0.60), "light blue": (0.45, 0.70, 0.95),
}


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


def in_view(cfg: SimConfig, point, margin: float = 0.08) -> bool:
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


class Occupancy:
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


U = tuple[float, float]
# kind -> (geom type, footprint, half-size ranges): the usual clutter ...
KINDS: dict[str, tuple[str, str, tuple[U, ...]]] = {
    "box": ("box", "rect", ((0.018, 0.03), (0.018, 0.03), (0.015, 0.035))),
    "cylinder": ("cylinder", "circle", ((0.015, 0.028), (0.02, 0.05))),
    "book": ("box", "rect", ((0.05, 0.075), (0.035, 0.05), (0.008, 0.015))),
    "ball": ("sphere", "circle", ((0.018, 0.03),)),
}
# ... and what randomised clutter adds (simulate.randomise.distractors): a mug of the task cup's
# size (a lookalike in shape, never in colour), a standing capsule, a tall carton, an ellipsoid
MORE_KINDS: dict[str, tuple[str, str, tuple[U, ...]]] = {
    "mug": ("cylinder", "circle", ((0.026, 0.036), (0.03, 0.05))),
    "capsule": ("capsule", "circle", ((0.012, 0.02), (0.02, 0.04))),
    "carton": ("box", "rect", ((0.025, 0.04), (0.02, 0.03), (0.05, 0.08))),
    "ellipsoid": ("ellipsoid", "rect", ((0.02, 0.04), (0.015, 0.03), (0.012, 0.025))),
}


def _centre_height(gtype: str, size: tuple) -> float:
    return {"sphere": size[0], "capsule": size[0] + size[-1]}.get(gtype, size[-1])


def _place(rng: np.random.Generator, occ: Occupancy, cfg: SimConfig, gtype: str, footprint: str,
           ranges: tuple[U, ...]) -> tuple | None:
    """(centre, yaw, size) of one object clear of ``occ`` and inside every view, or None."""
    for _ in range(200):
        x = rng.uniform(-0.30, 0.30)
        y = rng.uniform(-0.22, 0.32)
        yaw = rng.uniform(-math.pi, math.pi)
        size = tuple(rng.uniform(lo, hi) for lo, hi in ranges)
        fp = ("rect", x, y, size[0], size[1], yaw) if footprint == "rect" else ("circle", x, y, size[0])
        if occ.free(fp, margin=0.03) and in_view(cfg, (x, y, size[-1])):
            occ.add(fp)
            return (x, y, _centre_height(gtype, size)), yaw, size
    return None  # table too full: one distractor fewer


def _body(name: str, gtype: str, pos: tuple, yaw: float, size: tuple, look: str) -> str:
    return f"""
    <body name="{name}" pos="{_f(*pos)}" quat="{_f(*yaw_quat(yaw))}">
      <geom name="{name}" type="{gtype}" size="{_f(*size)}" {look}/>
    </body>"""


def distractors(rng: np.random.Generator, occ: Occupancy, keepout: list[tuple], n: int,
                 cfg: SimConfig) -> tuple[str, list[dict]]:
    """Static clutter in colours no prompt uses; never in a task object's line of sight."""
    for fp in keepout:
        occ.add(fp)
    colours = list(DISTRACTOR_COLOURS)
    rng.shuffle(colours)
    xml, info = [], []
    for i in range(n):
        kind = list(KINDS)[int(rng.integers(len(KINDS)))]
        colour = colours[i % len(colours)]
        gtype = KINDS[kind][0]
        placed = _place(rng, occ, cfg, *KINDS[kind])
        if placed is None:
            continue
        pos, yaw, size = placed
        xml.append(_body(f"distractor{i}", gtype, pos, yaw, size, f'material="mat_{colour.replace(" ", "_")}"'))
        info.append({"name": f"distractor{i}", "kind": kind, "colour": colour, "pos": list(pos), "size": list(size)})
    return "".join(xml), info


def varied_distractors(rng: np.random.Generator, occ: Occupancy, keepout: list[tuple], count: tuple[int, int],
                       cfg: SimConfig) -> tuple[str, list[dict]]:
    """Randomised clutter (simulate.randomise.distractors): ``count`` objects of every kind in
    KINDS and MORE_KINDS, each in a palette colour of its own shade. The hue stays the palette's,
    so no distractor takes a task object's colour word; saturation and brightness vary."""
    for fp in keepout:
        occ.add(fp)
    kinds = {**KINDS, **MORE_KINDS}
    colours = list(DISTRACTOR_COLOURS)
    xml, info = [], []
    for i in range(int(rng.integers(count[0], count[1] + 1))):
        kind = list(kinds)[int(rng.integers(len(kinds)))]
        colour = colours[int(rng.integers(len(colours)))]
        h, sat, val = colorsys.rgb_to_hsv(*DISTRACTOR_COLOURS[colour])
        rgb = colorsys.hsv_to_rgb(h, sat * rng.uniform(0.75, 1.0), min(1.0, val * rng.uniform(0.7, 1.1)))
        placed = _place(rng, occ, cfg, *kinds[kind])
        if placed is None:
            continue
        pos, yaw, size = placed
        name = f"distractor{i}"
        xml.append(_body(name, kinds[kind][0], pos, yaw, size, f'rgba="{_f(*rgb, 1)}"'))
        info.append({"name": name, "kind": kind, "colour": colour, "rgb": [float(c) for c in rgb],
                     "pos": list(pos), "size": list(size)})
    return "".join(xml), info


def sight_keepout(x: float, y: float, half_width: float) -> tuple:
    """The strip between an object and the cameras (at -y), where clutter would occlude it."""
    depth = 0.35
    return ("rect", x, y - depth / 2, half_width, depth / 2, 0.0)
