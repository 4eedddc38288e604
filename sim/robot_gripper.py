"""The robot evaluation env's gripper: a dark-metal parallel gripper for sim/scenes.py.

Same pad geometry, friction, pad frames and TCP frame as the demonstrator's tool
(sim/grippers.py), so tactile readings and grasp offsets mean the same; different looks (dark
gunmetal housing, a blue band, a flange and a robot link instead of a hand and forearm).
``sim.scenes.GRIPPERS["robot"]`` builds it, so ``build_scene(..., gripper="robot")`` works.
"""

from __future__ import annotations

import numpy as np

from sim.grippers import FINGER_TRAVEL, GripperParts, GripperSpec, _f, finger_xml

ROBOT_KP = 1500.0  # N/m finger position servo
ROBOT_FORCE_LIMIT = 25.0  # N per finger (the gripper's rating)
ROBOT_START = (0.0, 0.10, 0.26)  # the robot waits up and back, in view


def robot_gripper(rng: np.random.Generator, start_pos, start_quat, prefix: str = "robot_") -> GripperParts:
    """A dark anodised parallel gripper: the demonstrator's pads and finger layout (so the
    tactile pads and TCP frame are the same), a boxy housing and a flange, no hand or arm."""
    p = prefix
    vis = 'contype="0" conaffinity="0"'
    assets = f"""
    <material name="{p}metal" rgba=".24 .25 .28 1" specular="0.8" shininess="0.9"/>
    <material name="{p}accent" rgba=".14 .26 .52 1" specular="0.4" shininess="0.5"/>
    <material name="{p}pad" rgba=".30 .30 .32 1" specular="0.1" shininess="0.1"/>"""
    worldbody = f"""
    <body name="{p}mocap" mocap="true" pos="{_f(*start_pos)}" quat="{_f(*start_quat)}"/>
    <body name="{p}hand" pos="{_f(*start_pos)}" quat="{_f(*start_quat)}" gravcomp="1">
      <freejoint name="{p}hand"/>
      <inertial pos="0 0 0.1" mass="0.6" diaginertia="0.003 0.003 0.002"/>
      <site name="{p}tcp" pos="0 0 0" size="0.004" group="5"/>
      <geom name="{p}palm" type="box" size="0.060 0.026 0.014" pos="0 0 0.078" material="{p}metal"/>
      <geom name="{p}housing" type="box" size="0.036 0.034 0.03" pos="0 0 0.122" material="{p}metal" {vis}/>
      <geom name="{p}stripe" type="box" size="0.0362 0.0342 0.004" pos="0 0 0.14" material="{p}accent" {vis}/>
      <geom name="{p}flange" type="cylinder" size="0.04 0.012" pos="0 0 0.164" material="{p}metal" {vis}/>
      <geom name="{p}link" type="cylinder" size="0.032 0.08" pos="0 0 0.256" material="{p}accent" {vis}/>
      {finger_xml(p, "left", -1.0, f"{p}pad")}
      {finger_xml(p, "right", 1.0, f"{p}pad")}
    </body>"""
    equality = f"""
    <weld name="{p}weld" body1="{p}mocap" body2="{p}hand" relpose="0 0 0 1 0 0 0"
          solref="0.01 1" solimp="0.95 0.99 0.001"/>"""
    actuators = "".join(f"""
    <position name="{p}{side}" joint="{p}finger_{side}" kp="{ROBOT_KP}" ctrlrange="0 {FINGER_TRAVEL}"
              forcerange="{_f(-ROBOT_FORCE_LIMIT, ROBOT_FORCE_LIMIT)}"/>""" for side in ("left", "right"))
    contact = f"""
    <exclude body1="{p}hand" body2="{p}finger_left"/>
    <exclude body1="{p}hand" body2="{p}finger_right"/>
    <exclude body1="{p}finger_left" body2="{p}finger_right"/>"""
    spec = GripperSpec(kind="robot", root_body=f"{p}hand", mocap_body=f"{p}mocap",
                       bodies=(f"{p}mocap", f"{p}hand", f"{p}finger_left", f"{p}finger_right"),
                       pad_geoms=(f"{p}pad_left", f"{p}pad_right"), pad_sites=(f"{p}pad_left", f"{p}pad_right"),
                       finger_joints=(f"{p}finger_left", f"{p}finger_right"), actuators=(f"{p}left", f"{p}right"),
                       tcp_site=f"{p}tcp", finger_travel=FINGER_TRAVEL, finger_kp=ROBOT_KP,
                       force_limit=ROBOT_FORCE_LIMIT)
    return GripperParts(assets, worldbody, equality, actuators, contact, spec)

