"""When the runner lets go: the task's release rule (``tasks.<name>.release``) applied step by step.

    rule = ReleaseRule(spec.release, deploy_params.release, touch=True)
    rule.start(grip_n)                                  # at the grasp
    d = rule.step(grip_n, lifted_m, shear, step, planned_speed_m_s)  # every control step after it
    d.action in ("carry", "hold", "release", "complete")

Once the object has been carried (lifted more than 2 cm after the first steps), the policy's
grip force falling under ``release.below_n`` is its signal to let go, confirmed over
``release.confirm_steps`` consecutive steps; meanwhile the grip and the pose hold ("hold").
The rules:

- ``set_down``: "release" at the confirmation, or at the first low step while the pads show
  that something else holds the object (``deploy.release.supported``, from the pads' shear;
  tactile only). Shear from a support pushing back is not slip: the slip reflex ignores it.
- ``policy_force``: "release" at the confirmation only (no support check).
- ``hold``: never opens; at the confirmation the motion has ended and the trial is "complete"
  (a tool the robot keeps in hand). So does a plan come to rest: once carried, the planned
  path slower than ``release.still_m_s`` for ``release.still_steps`` steps (``planned_speed_m_s``).

Without touch (``touch=False``: a policy that takes no tactile input, where the runner never
reads the pads) there is no shear to see a support in, so ``set_down`` acts as ``policy_force``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from deploy.config import ReleaseParams
from pipeline.tasks import RELEASE_RULES

CARRIED_LIFT_M = 0.02  # lifted more than this: the object is carried
SETTLE_STEPS = 3  # control steps after the grasp before a low force can mean "let go"


@dataclass(frozen=True)
class ReleaseDecision:
    action: str  # carry: follow the plan | hold: keep pose and grip | release: open | complete: done, closed
    grip_n: float  # the grip force setpoint for this step
    slip_shear: np.ndarray  # the shear the slip reflex may act on
    why: str = ""


class ReleaseRule:
    def __init__(self, rule: str, params: ReleaseParams, touch: bool) -> None:
        if rule not in RELEASE_RULES:
            raise ValueError(f"release rule must be one of {', '.join(RELEASE_RULES)}, got {rule!r}")
        self.rule, self.p, self.touch = rule, params, bool(touch)
        self.start(0.0)

    def start(self, grip_n: float) -> None:
        """A new grasp at ``grip_n`` newtons."""
        self.grip_set = float(grip_n)  # the last confident (above below_n) grip setpoint
        self.low_steps = 0
        self.max_lift = 0.0
        self.carried_shear: float | None = None  # running mean of the total pad shear while carried
        self.still_steps = 0

    def step(self, grip_n: float, lifted_m: float, shear: np.ndarray, step: int,
             planned_speed_m_s: float | None = None) -> ReleaseDecision:
        """``planned_speed_m_s``: the planned gripper path's mean speed ahead (the hold rule's rest)."""
        self.max_lift = max(self.max_lift, float(lifted_m))
        carried = step > SETTLE_STEPS and self.max_lift > CARRIED_LIFT_M
        if self.rule == "hold":
            still = carried and planned_speed_m_s is not None and planned_speed_m_s < self.p.still_m_s
            self.still_steps = self.still_steps + 1 if still else 0
            if self.still_steps >= self.p.still_steps:  # (no support check under this rule)
                return ReleaseDecision("complete", self.grip_set, shear, "hold: the plan came to rest")
        supported = self._supported(carried, lifted_m, shear)
        slip_shear = np.zeros_like(shear) if supported else shear
        if not (carried and grip_n < self.p.below_n):
            self.low_steps = 0
            if grip_n >= self.p.below_n:
                self.grip_set = float(grip_n)
            return ReleaseDecision("carry", float(grip_n), slip_shear)
        self.low_steps += 1
        confirmed = self.low_steps >= self.p.confirm_steps
        if self.rule == "hold":
            if confirmed:
                return ReleaseDecision("complete", self.grip_set, slip_shear, "hold: the motion ended")
        elif confirmed or supported:
            return ReleaseDecision("release", self.grip_set, slip_shear,
                                   "set down: the pads show a support" if supported else "")
        # about to let go: hold the grip and the pose until the policy confirms the release
        # (moving on would push the object into the surface it is set down on)
        return ReleaseDecision("hold", self.grip_set, slip_shear)

    def _supported(self, carried: bool, lifted_m: float, shear: np.ndarray) -> bool:
        """Whether the object rests on something (deploy.release.supported); while it is carried
        clear of anything, the running mean of the total pad shear is its weight's share."""
        if not (self.touch and self.rule == "set_down" and carried):
            return False
        total = float(np.sum(shear))
        supported = self.p.supported(total, self.carried_shear)
        if not supported and lifted_m > CARRIED_LIFT_M:
            c = self.carried_shear
            self.carried_shear = total if c is None else 0.8 * c + 0.2 * total
        return supported
