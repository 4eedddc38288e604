"""Loading a policy for deploy: an export folder's frozen programs (or its eager policy), and
what the loaded policy takes.

    policy = load_frozen("models/stack/frozen/ours")
    takes_touch(policy)                                 # its inputs include tactile

Kept apart from the runner so the planner's prediction process (deploy.prediction_process)
loads a policy exactly as the loop does without importing the loop.
"""

from __future__ import annotations

from typing import Any


def load_frozen(path, eager: bool = False) -> Any:
    """The export's frozen programs (ocra_policy.frozen: torch.export programs, DDIM in plain
    torch; no model code, no diffusers); ``eager``: the eager policy from the same folder's
    safetensors (ocra_policy.load), for comparisons. Both have predict, actions_to_poses, config."""
    if eager:
        from ocra_policy.load import load_policy

        policy = load_policy(path)
    else:
        from ocra_policy.frozen import load_frozen_policy

        policy = load_frozen_policy(path)
    # where it came from: the planner's prediction process loads the same (deploy.prediction_process)
    policy.source_dir, policy.loaded_eager = str(path), bool(eager)
    return policy


def takes_touch(policy) -> bool:
    """Whether the policy's inputs include tactile (then it gets touch at run time, else none)."""
    from ocra_policy.observation import TACTILE

    return TACTILE in policy.config.input_keys
