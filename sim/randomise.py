"""Per-episode randomised rigs and looks (`simulate.randomise`, docs/sim.md "Randomised scenes").

A user's recordings come from their own rig, in their own room. With `randomise` on, each
episode draws its cameras (``episode_cameras``) and its look (``episode_look``: lights and
textures) from ranges, from a seed stream of its own: the scene's objects, the demonstrator and
the sensors draw from theirs as before, so an episode with and without randomisation is the same
demonstration seen differently.

Cameras: each one sits on a sphere around its own look-at point (the workspace's centre, jittered)
at its own azimuth, elevation and distance; cam0 and cam1 are ``separation_deg`` apart in
azimuth, around the rig's middle azimuth. So a draw is anything from a narrow pair to a strongly
converging one: the angle between the optical axes is a little less than the separation (the
cameras look down; 8-41 deg over the default ranges), and the baseline is the chord between the
two (about 2 d cos(elevation) sin(separation / 2): 5 to 60 cm with the default ranges).
The task objects keep their colours (the prompts name them); the table and floor take muted
colours only, so no surface takes a task object's colour word. The clutter (``distractors``)
draws its count, kinds and shades from a seed of its own (``Look.clutter_seed``), after the
scene's usual clutter is drawn and set aside, so the scene's stream is consumed as without it.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, replace

import numpy as np

from sim.config import CameraPose, RandomiseConfig, SimConfig

WORKSPACE_CENTRE = (0.0, 0.03, 0.0)  # where the presets look: the table's middle, in front of the tray


@dataclass(frozen=True)
class Look:
    """One episode's lights, textures and clutter (None: the world's usual one, sim/scenes.py)."""

    table_rgb: tuple[float, float, float] | None = None
    table_repeat: int | None = None  # texture tiles per metre (1: one aperiodic tile)
    table_marks: float | None = None  # share of texels that are marks
    floor_rgb: tuple[float, float, float] | None = None
    wall: float | None = None
    clutter_seed: int | None = None  # the clutter's own draw (randomise.distractors; sim.clutter.varied_distractors)
    key_pos: tuple[float, float, float] | None = None
    key_rgb: tuple[float, float, float] | None = None
    fill: float | None = None
    ambient: float | None = None
    headlight: float | None = None

    def summary(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items() if v is not None}


def _muted(rng: np.random.Generator, value: tuple[float, float]) -> tuple[float, float, float]:
    # low saturation: no surface may take a task object's colour word (red cup, pink box, ...)
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.0, 0.3), rng.uniform(*value))
    return (r, g, b)


def episode_look(r: RandomiseConfig, rng: np.random.Generator) -> Look:
    """The textures (r.textures), lights (r.lights) and clutter (r.distractors) of one episode,
    drawn in that order; the clutter's seed comes last, so turning it on leaves the others' draws
    as they were."""
    look = Look()
    if r.textures:
        look = replace(look, table_rgb=_muted(rng, (0.35, 0.75)), table_repeat=int(rng.integers(1, 8)),
                       table_marks=float(rng.uniform(0.05, 0.3)), floor_rgb=_muted(rng, (0.2, 0.5)),
                       wall=float(rng.uniform(0.5, 0.85)))
    if r.lights:
        warm = rng.uniform(-1.0, 1.0)  # colour temperature: warm (+) to cool (-)
        key = rng.uniform(0.4, 0.85)
        look = replace(look, key_pos=(float(rng.uniform(-0.4, 0.9)), float(rng.uniform(-0.6, 0.3)),
                                      float(rng.uniform(1.2, 2.0))),
                       key_rgb=(key * (1 + 0.06 * warm), key, key * (1 - 0.08 * warm)),
                       fill=float(rng.uniform(0.1, 0.35)), ambient=float(rng.uniform(0.18, 0.36)),
                       headlight=float(rng.uniform(0.22, 0.4)))
    if r.distractors:
        look = replace(look, clutter_seed=int(rng.integers(2**31)))
    return look


def episode_cameras(names: list[str], r: RandomiseConfig, rng: np.random.Generator) -> dict[str, CameraPose]:
    """Cameras ``names`` (cam0 leftmost) spread ``separation_deg`` in azimuth around the table."""
    mid = rng.uniform(*r.azimuth_deg)
    sep = rng.uniform(*r.separation_deg)
    n = len(names)
    out = {}
    for i, name in enumerate(names):
        az = math.radians(mid + (sep * (i / (n - 1) - 0.5) if n > 1 else 0.0))
        el = math.radians(rng.uniform(*r.elevation_deg))
        d = rng.uniform(*r.distance_m)
        look = np.add(WORKSPACE_CENTRE, [*rng.uniform(-r.lookat_jitter_m, r.lookat_jitter_m, 2), 0.0])
        pos = look + d * np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
        out[name] = CameraPose(pos=tuple(float(x) for x in pos), lookat=tuple(float(x) for x in look),
                               fovy_deg=float(rng.uniform(*r.fovy_deg)))
    return out


def rig_figures(cameras: dict[str, CameraPose]) -> dict:
    """Baseline and the angle between the optical axes of the first two cameras (meta.json's extra)."""
    a, b = list(cameras.values())[:2]
    axis = [np.subtract(c.lookat, c.pos) / np.linalg.norm(np.subtract(c.lookat, c.pos)) for c in (a, b)]
    angle = math.degrees(math.acos(float(np.clip(axis[0] @ axis[1], -1.0, 1.0))))
    return {"baseline_m": float(np.linalg.norm(np.subtract(b.pos, a.pos))), "convergence_deg": angle}


def episode_config(cfg: SimConfig, rng: np.random.Generator) -> tuple[SimConfig, Look, dict]:
    """The episode's config (its own cameras when ``cfg.randomise.rig``), its look, and what was
    drawn (for meta.json's extra)."""
    r = cfg.randomise
    drawn: dict = {}
    if r.rig:
        cams = episode_cameras(cfg.camera_names, r, rng)
        cfg = replace(cfg, rig=None, cameras=cams)
        drawn["rig"] = rig_figures(cams) if len(cams) > 1 else {}
    look = episode_look(r, rng)
    if r.lights or r.textures or r.distractors:
        drawn["look"] = look.summary()
    return cfg, look, drawn


def randomised(cfg: SimConfig, seed: int) -> tuple[SimConfig, Look | None, dict]:
    """Episode ``seed``'s config, look and draws when ``cfg.randomise`` asks for any; drawn from
    the sixth child of the episode's seed (sim/demos.py draws from the first five)."""
    if not cfg.randomise.any:
        return cfg, None, {}
    return episode_config(cfg, np.random.default_rng(np.random.SeedSequence(seed).spawn(6)[5]))
