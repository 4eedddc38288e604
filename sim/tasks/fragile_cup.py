"""Fragile Cup: a light, thin-walled paper cup is carried onto a pink box without crushing it.

Prompts: "red paper cup", context ["pink box"]. The layout is Stack's (the cup left or right of
the box, sim/tasks/stack.py), the box lower (40 mm). The cup weighs 20 g.

The cup's walls give way once a pad presses on it harder than ``CRUSH_N`` (the simpler model
of issue 14: a threshold on the grip's normal force, not a deforming body). The recorder
checks the grip at every physics step (``CRUSH_N`` declares it, sim/trial_recorder.py), so a
squeeze between two control steps counts too.

The demonstrator is the shared pick-carry-place script gripping gently: its squeeze per pad is
drawn from ``GRIP_FORCE_N``, below the threshold (the shared ``simulate.demonstrator
.grip_force_n``, 5-9 N, would crush the cup). The policy must learn that force.

Success: upright on the pink box, released, never dropped, and never crushed. A crush is a
process failure with the peak force in its reason.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.formats import Prompts
from sim.judge import Trial, judge_pick_place
from sim.pick_carry_place import PickCarryPlace, draw_style
from sim.scenes import Layout
from sim.tasks.stack import cup_and_box_scene

PROMPTS = Prompts("red paper cup", ("pink box",))
DURATION_S = 4.5

CUP_MASS = 0.020  # a paper cup: 20 g (issue 14: <= 30 g), its walls as thin as Stack's
CRUSH_N = 4.0  # normal force of one pad past which the walls give way
GRIP_FORCE_N = (1.5, 3.0)  # the demonstrator's gentle squeeze per pad, below CRUSH_N
BOX_HALF = (0.06, 0.055, 0.02)  # 120 x 110 x 40 mm
BOX_MASS = 0.3
# pink (renders at OpenCV hue 160-172, saturation 60-100): inside masks.classical.colours.pink,
# below red's saturation range, so the red cup's mask never takes the box
ASSETS = """
    <material name="mat_box_pink" rgba=".97 .60 .72 1" specular="0.1" shininess="0.2"/>"""


def scene(rng: np.random.Generator, cfg, variant: str | None = None) -> Layout:
    if variant is not None:
        raise ValueError(f"fragile_cup has no scene variants, got {variant!r}")
    return cup_and_box_scene(rng, PROMPTS, CUP_MASS, BOX_HALF, BOX_MASS, "mat_box_pink", extra={"crush_n": CRUSH_N})


class GentlePickCarryPlace(PickCarryPlace):
    """Pick-carry-place with the squeeze drawn from ``GRIP_FORCE_N`` (the rest of the style
    from ``simulate.demonstrator``)."""

    def _draw_style(self, rng, cfg, duration):
        return draw_style(rng, replace(cfg, grip_force_n=GRIP_FORCE_N), duration)


demonstrator = GentlePickCarryPlace


def judge(trial: Trial) -> dict:
    """The pick-and-place judge, then the crush: a cup pressed past ``CRUSH_N`` fails however
    it ended (a safety stop stays the reason when there was one)."""
    verdict = judge_pick_place(trial)
    peak = float(trial.log.peak_grip_n)
    verdict["grip"] = {"peak_n": peak, "crush_n": CRUSH_N, "crushed": peak > CRUSH_N}
    if peak > CRUSH_N and not trial.stop_reason:
        verdict.update(outcome="process_failure",
                       reason=f"crushed: a pad pressed the cup with {peak:.1f} N (its walls give way past "
                              f"{CRUSH_N:g} N)")
    return verdict
