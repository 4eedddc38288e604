"""What deployment may import: loading a frozen policy and the data layouts around predict().

deploy/ imports this module (or `ocra_train.load_policy`) and never the training code.
"""

from pipeline.actions import ACTION_DIM, STATE_DIM, actions_to_poses, pose_to_state, state_to_pose
from ocra_train.configuration import PolicyConfig
from ocra_train.export import load_policy
from ocra_train.observation import (
    ACTION,
    POINT_CLOUD,
    SCENE_CLOUD,
    STATE,
    TACTILE,
    image_key,
    resize_rgb,
)
from ocra_train.policy import DiffusionPolicy

__all__ = [
    "ACTION", "ACTION_DIM", "POINT_CLOUD", "SCENE_CLOUD", "STATE", "STATE_DIM", "TACTILE",
    "DiffusionPolicy", "PolicyConfig", "actions_to_poses", "image_key", "load_policy",
    "pose_to_state", "resize_rgb", "state_to_pose",
]
