"""Mirror augmentation: a training window reflected through the world's x = 0 plane.

For a task whose layouts are symmetric about x = 0 (Stack: the cup and the box are drawn from
x-symmetric ranges, and the two cameras sit at x = +-0.1 m looking alike), the mirrored window
is another valid demonstration: the cup carried from right to left onto the box is now carried
from left to right. Twelve demonstrations can fall unevenly (the default Stack demos: 10 of 12
carry the cup leftwards), and the policy then fails the other way round; the mirrored copies
give every layout its twin.

The reflection M = diag(-1, 1, 1) acts on points and translations as x -> -x and on a rotation
as R -> M R M (a proper rotation again). In the 6D layout [c0, c1] (the first two columns of R)
that is c0 -> (c0x, -c0y, -c0z), c1 -> (-c1x, c1y, c1z); a relative action's rotation
dR = R_{t+1} R_t^T transforms the same way. Labels, grip force and touch are left as recorded:
the grasp presses both pads alike, and a carried weight's shear is along gravity, which the
mirror keeps. Images are not mirrored (a flipped view is no camera's), so RGB variants train
unmirrored. Not for a task whose goal sits on a fixed side (Weight Sort's trays): there the
mirror would teach the wrong side.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from ocra_train.observation import ACTION, POINT_CLOUD, SCENE_CLOUD, STATE

# x -> -x for translations; R -> M R M on the 6D rotation's two columns
POSE_SIGN = (-1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, 1.0, 1.0)
SIGNS = {
    POINT_CLOUD: (-1.0, 1.0, 1.0, 1.0),  # xyz + label
    SCENE_CLOUD: (-1.0, 1.0, 1.0),
    STATE: POSE_SIGN,
    ACTION: (*POSE_SIGN, 1.0),  # + grip force
}


def mirror_x(batch: Mapping[str, torch.Tensor], rows: torch.Tensor) -> dict[str, torch.Tensor]:
    """The batch with the windows where `rows` (B,) bool is True reflected through x = 0."""
    out = dict(batch)
    if not bool(rows.any()):
        return out
    for key, sign in SIGNS.items():
        if key not in batch:
            continue
        x = batch[key]
        if x.shape[-1] != len(sign):
            raise ValueError(f"mirror_x: '{key}' has {x.shape[-1]} features per row, expected {len(sign)}")
        flip = torch.tensor(sign, dtype=x.dtype)
        out[key] = torch.where(rows.view(-1, *[1] * (x.ndim - 1)), x * flip, x)
    return out
