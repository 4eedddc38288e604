"""Grippers that can be dropped into a task scene (sim/scenes.py).

A gripper contributes MJCF fragments (assets, a worldbody subtree, equality constraints,
actuators, contact exclusions) and a ``GripperSpec`` naming the parts the demonstrator,
renderer and truth recorder need (pads, pad sites, finger joints, actuators, mocap body).

The hand-held demonstrator tool lives here; the robot gripper (sim/robot_gripper.py) has its own
builder in ``sim.scenes.GRIPPERS`` and fills the same spec, so scenes, truth and hooks stay unchanged.

Demonstrator frame ("hand", also the TCP): origin midway between the two pad surfaces at the
pad centre, z up toward the palm and handle, x the closing axis (left finger at -x, right at
+x), y = z cross x. Pad frames (sites ``<prefix>pad_left`` / ``pad_right``): origin at the pad's
contact-surface centre, z = pad normal toward the grasped object, x along the finger toward
its tip, y = z cross x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Demonstrator tool dimensions (metres).
PAD_HALF = (0.0025, 0.012, 0.018)  # pad box half-sizes: thickness, width, length
FINGER_HALF = (0.004, 0.012, 0.043)
FINGER_TRAVEL = 0.05  # each finger: pad surface 0..50 mm from the centre line
FINGER_KP = 800.0  # N/m, position servo of each finger
FINGER_FORCE_LIMIT = 20.0  # N per finger
PALM_BOTTOM_Z = 0.064

SKIN_TONES = [
    (0.93, 0.76, 0.64), (0.87, 0.67, 0.53), (0.76, 0.57, 0.42), (0.62, 0.44, 0.31),
    (0.47, 0.33, 0.23),
]
SLEEVE_COLOURS = [(0.22, 0.27, 0.38), (0.35, 0.37, 0.40), (0.24, 0.33, 0.27), (0.42, 0.40, 0.50)]


@dataclass(frozen=True)
class GripperSpec:
    """Names of a gripper's parts inside the compiled model."""

    kind: str
    root_body: str  # the free body welded to the mocap target
    mocap_body: str
    bodies: tuple[str, ...]  # every body of the gripper (all segmentation label 0)
    pad_geoms: tuple[str, str]  # (left, right)
    pad_sites: tuple[str, str]  # pad frames, see module docstring
    finger_joints: tuple[str, str]
    actuators: tuple[str, str]
    tcp_site: str
    finger_travel: float  # max opening per finger (pad surface to centre line)
    finger_kp: float
    force_limit: float


@dataclass(frozen=True)
class GripperParts:
    assets: str
    worldbody: str
    equality: str
    actuators: str
    contact: str
    spec: GripperSpec


def _f(*v: float) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def finger_xml(p: str, side: str, sign: float, pad_material: str) -> str:
    """One finger with its tactile pad: the same geometry, friction and pad frame on every
    gripper, so tactile readings and grasp offsets mean the same on the demonstrator's tool
    and the robot's. sign -1: left finger (at -x), +1: right; joint q = pad-surface distance
    from the centre."""
    px, py, pz = PAD_HALF
    fx, fy, fz = FINGER_HALF
    site_axes = "0 0 -1 0 1 0" if sign < 0 else "0 0 -1 0 -1 0"
    return f"""
      <body name="{p}finger_{side}" gravcomp="1">
        <joint name="{p}finger_{side}" type="slide" axis="{_f(sign, 0, 0)}" range="0 {FINGER_TRAVEL}"
               damping="10" armature="0.002"/>
        <inertial pos="{_f(sign * 0.009, 0, 0.02)}" mass="0.03" diaginertia="2e-5 2e-5 5e-6"/>
        <geom name="{p}finger_{side}" type="box" size="{_f(fx, fy, fz)}"
              pos="{_f(sign * (2 * px + fx), 0, fz - 0.022)}" material="{p}metal"/>
        <geom name="{p}pad_{side}" type="box" size="{_f(px, py, pz)}" pos="{_f(sign * px, 0, 0)}"
              material="{pad_material}" condim="4" friction="1.2 0.02 0.0005" solref="0.01 1"
              solimp="0.95 0.99 0.001"/>
        <site name="{p}pad_{side}" pos="0 0 0" xyaxes="{site_axes}" size="0.003" group="5"/>
      </body>"""


def demonstrator_gripper(rng: np.random.Generator, start_pos, start_quat,
                         prefix: str = "demo_") -> GripperParts:
    """The hand-held demonstration tool: a grey two-finger gripper with soft dark pads, a
    pistol-grip handle held by a skin-toned hand and forearm (the person's arm, visual only).
    Looks like a UMI-style handheld gripper, clearly not a robot."""
    p = prefix
    skin = SKIN_TONES[int(rng.integers(len(SKIN_TONES)))]
    sleeve = SLEEVE_COLOURS[int(rng.integers(len(SLEEVE_COLOURS)))]
    grey = 0.42 + 0.08 * rng.random()
    tool = (grey, grey, grey + 0.03)
    dark = (0.12, 0.12, 0.13)

    assets = f"""
    <material name="{p}metal" rgba="{_f(*tool, 1)}" specular="0.4" shininess="0.5"/>
    <material name="{p}plastic" rgba="{_f(0.20, 0.21, 0.23, 1)}" specular="0.2" shininess="0.3"/>
    <material name="{p}rubber" rgba="{_f(*dark, 1)}" specular="0.05" shininess="0.1"/>
    <material name="{p}skin" rgba="{_f(*skin, 1)}" specular="0.15" shininess="0.25"/>
    <material name="{p}sleeve" rgba="{_f(*sleeve, 1)}" specular="0.05" shininess="0.1"/>"""

    # Visual-only parts (the person's hand and arm, the tool housing) don't collide.
    vis = 'contype="0" conaffinity="0"'
    worldbody = f"""
    <body name="{p}mocap" mocap="true" pos="{_f(*start_pos)}" quat="{_f(*start_quat)}"/>
    <body name="{p}hand" pos="{_f(*start_pos)}" quat="{_f(*start_quat)}" gravcomp="1">
      <freejoint name="{p}hand"/>
      <inertial pos="0 0.02 0.12" mass="0.4" diaginertia="0.002 0.002 0.001"/>
      <site name="{p}tcp" pos="0 0 0" size="0.004" group="5"/>
      <geom name="{p}palm" type="box" size="{_f(0.058, 0.022, 0.012)}" pos="{_f(0, 0, PALM_BOTTOM_Z + 0.012)}"
            material="{p}metal"/>
      <geom name="{p}rail" type="box" size="{_f(0.052, 0.005, 0.004)}" pos="{_f(0, -0.022, PALM_BOTTOM_Z + 0.012)}"
            material="{p}plastic" {vis}/>
      <geom name="{p}housing" type="box" size="{_f(0.032, 0.026, 0.02)}" pos="{_f(0, 0.004, PALM_BOTTOM_Z + 0.044)}"
            material="{p}plastic" {vis}/>
      <geom name="{p}handle" type="capsule" fromto="{_f(0, 0.012, 0.118, 0, 0.06, 0.215)}" size="0.016"
            material="{p}plastic" {vis}/>
      <geom name="{p}trigger" type="box" size="{_f(0.006, 0.012, 0.004)}" pos="{_f(0, -0.004, 0.14)}"
            euler="{_f(-0.45, 0, 0)}" material="{p}metal" {vis}/>
      <geom name="{p}fist" type="ellipsoid" size="{_f(0.043, 0.037, 0.05)}" pos="{_f(0, 0.04, 0.17)}"
            euler="{_f(-0.46, 0, 0)}" material="{p}skin" {vis}/>
      <geom name="{p}thumb" type="capsule" fromto="{_f(-0.03, 0.02, 0.15, -0.036, -0.005, 0.2)}" size="0.011"
            material="{p}skin" {vis}/>
      <geom name="{p}forearm" type="capsule" fromto="{_f(0, 0.07, 0.215, 0, 0.32, 0.36)}" size="0.033"
            material="{p}skin" {vis}/>
      <geom name="{p}sleeve" type="capsule" fromto="{_f(0, 0.27, 0.335, 0, 0.55, 0.49)}" size="0.046"
            material="{p}sleeve" {vis}/>
      {finger_xml(p, "left", -1.0, f"{p}rubber")}
      {finger_xml(p, "right", 1.0, f"{p}rubber")}
    </body>"""

    equality = f"""
    <weld name="{p}weld" body1="{p}mocap" body2="{p}hand" relpose="0 0 0 1 0 0 0"
          solref="0.01 1" solimp="0.95 0.99 0.001"/>"""
    actuators = "".join(f"""
    <position name="{p}{side}" joint="{p}finger_{side}" kp="{FINGER_KP}" ctrlrange="0 {FINGER_TRAVEL}"
              forcerange="{_f(-FINGER_FORCE_LIMIT, FINGER_FORCE_LIMIT)}"/>""" for side in ("left", "right"))
    contact = f"""
    <exclude body1="{p}hand" body2="{p}finger_left"/>
    <exclude body1="{p}hand" body2="{p}finger_right"/>
    <exclude body1="{p}finger_left" body2="{p}finger_right"/>"""
    spec = GripperSpec(
        kind="demonstrator",
        root_body=f"{p}hand",
        mocap_body=f"{p}mocap",
        bodies=(f"{p}mocap", f"{p}hand", f"{p}finger_left", f"{p}finger_right"),
        pad_geoms=(f"{p}pad_left", f"{p}pad_right"),
        pad_sites=(f"{p}pad_left", f"{p}pad_right"),
        finger_joints=(f"{p}finger_left", f"{p}finger_right"),
        actuators=(f"{p}left", f"{p}right"),
        tcp_site=f"{p}tcp",
        finger_travel=FINGER_TRAVEL,
        finger_kp=FINGER_KP,
        force_limit=FINGER_FORCE_LIMIT,
    )
    return GripperParts(assets, worldbody, equality, actuators, contact, spec)
