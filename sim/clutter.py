"""Clutter on the table: distractor objects in colours no prompt uses, placed by rejection
sampling on an occupancy grid of the table top (``Occupancy``), outside the task objects'
keep-outs and their lines of sight (``sight_keepout``), and inside every camera's view
(``in_view``). Also the MJCF helpers the scene builders share (``_f``, ``yaw_quat``,
``look_xyaxes``) and the table's extent the grid covers.
"""

from __future__ import annotations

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


def distractors(rng: np.random.Generator, occ: Occupancy, keepout: list[tuple], n: int,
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
            if occ.free(fp, margin=0.03) and in_view(cfg, (x, y, size[-1])):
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


def sight_keepout(x: float, y: float, half_width: float) -> tuple:
    """The strip between an object and the cameras (at -y), where clutter would occlude it."""
    depth = 0.35
    return ("rect", x, y - depth / 2, half_width, depth / 2, 0.0)
