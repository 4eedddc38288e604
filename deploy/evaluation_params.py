"""The ``evaluate`` and ``paper`` sections of params.yaml: the closed-loop protocol
(docs/evaluate.md) and the paper's extra analyses (docs/paper.md)::

    evaluate:
      trials: 20
      split: test                             # val: for choosing params; test: the reported tables
      seed_offset: {val: 100000, test: 200000}
      variants: [ours, dp_rgb, dp_wo_oc]      # a row may name an online depth: ours@sensor
      camera_override: {camera: cam1, pos: [0.3, -0.5, 0.45], lookat: [0.0, 0.03, 0.0], fovy_deg: 50}
    paper:
      view_generalisation: {task: stack, variants: [ours, ours@sensor], camera_override: {...}}
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import section


@dataclass(frozen=True)
class CameraOverride:
    """Replace one rig camera with a novel pose at test time (view generalisation)."""

    camera: str
    pos: tuple[float, float, float]
    lookat: tuple[float, float, float]
    fovy_deg: float = 50.0

    def __post_init__(self) -> None:
        if sum((b - a) ** 2 for a, b in zip(self.pos, self.lookat)) < 1e-8:
            raise ValueError("camera_override.lookat: must differ from pos")
        if not 5.0 <= self.fovy_deg <= 150.0:
            raise ValueError(f"camera_override.fovy_deg: expected 5..150, got {self.fovy_deg}")


SPLITS = ("val", "test")


@section("evaluate")
@dataclass(frozen=True)
class EvaluateParams:
    """The evaluation protocol (docs/evaluate.md): ``trials`` closed-loop trials per variant on
    one seed split. ``val`` (seeds task seed + 100000 + i) is where params and defaults are
    chosen; every default so far was chosen on its first ten seeds. ``test`` (task seed +
    200000 + i) is for the reported tables only. Both are disjoint from each other and from
    every simulated task's demonstration seeds (``trial_seeds`` refuses an overlap)."""

    trials: int = 20
    split: Literal["val", "test"] = "test"
    # the first trial seed of each split, added to the task's seed
    seed_offset: dict[str, int] = field(default_factory=lambda: {"val": 100_000, "test": 200_000})
    variants: list[str] = field(default_factory=lambda: ["ours"])
    camera_override: CameraOverride | None = None
    max_trial_s: float = 30.0  # per pick (tasks.<task>.picks)
    video: bool = True
    # trials in parallel, one process each (single-threaded torch); null = one per core
    # (OCRA_WORKERS overrides). Outcomes don't depend on it: a trial runs on the simulator's clock.
    workers: int | None = None

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers: must be >= 1 or null, got {self.workers}")
        if self.trials < 1:
            raise ValueError(f"trials: must be >= 1, got {self.trials}")
        if self.split not in SPLITS:
            raise ValueError(f"split: expected one of {', '.join(SPLITS)}, got {self.split!r}")
        if sorted(self.seed_offset) != sorted(SPLITS):
            raise ValueError(f"seed_offset: expected one offset per split ({', '.join(SPLITS)}), "
                             f"got {sorted(self.seed_offset)}")
        if min(self.seed_offset.values()) < 1:
            raise ValueError(f"seed_offset: offsets must be >= 1, got {self.seed_offset}")
        if not self.variants:
            raise ValueError("variants: name at least one policy variant")
        if self.max_trial_s <= 0:
            raise ValueError(f"max_trial_s: must be > 0, got {self.max_trial_s}")

    def split_seeds(self, task_seed: int, split: str | None = None) -> range:
        split = split or self.split
        if split not in SPLITS:
            raise ValueError(f"evaluate split must be one of {', '.join(SPLITS)}, got {split!r}")
        first = task_seed + self.seed_offset[split]
        return range(first, first + self.trials)

    def trial_seeds(self, task_seed: int, demonstrations: Mapping[str, range] | int,
                    split: str | None = None) -> list[int]:
        """Seeds of the evaluation trials of ``split`` (default ``self.split``). Raises if they
        meet the other split's or any demonstration's: ``demonstrations`` maps each simulated
        task to its demonstration seeds (an int: this task's number of demonstrations)."""
        if isinstance(demonstrations, int):
            demonstrations = {"this task": range(task_seed, task_seed + demonstrations)}
        split = split or self.split
        seeds = self.split_seeds(task_seed, split)
        other = next(s for s in SPLITS if s != split)
        if _overlap(seeds, self.split_seeds(task_seed, other)):
            raise ValueError(
                f"evaluate.seed_offset: the {split} seeds {_span(seeds)} overlap the {other} seeds "
                f"{_span(self.split_seeds(task_seed, other))} at {self.trials} trials: keep "
                f"seed_offset.val and seed_offset.test more than evaluate.trials apart")
        for task, demos in demonstrations.items():
            if _overlap(seeds, demos):
                raise ValueError(
                    f"evaluate.seed_offset.{split}={self.seed_offset[split]}: the {split} seeds "
                    f"{_span(seeds)} overlap the demonstration seeds {_span(demos)} of {task}: move "
                    "the offset (or the task's seed) so that the ranges are apart")
        return list(seeds)


@dataclass(frozen=True)
class ViewGeneralisationParams:
    """The paper's view-generalisation test: ``task``'s frozen ``variants`` on the evaluate
    split's trial seeds, with one rig camera replaced by a view the demonstrations never had
    (stages.evaluate --view-generalisation; docs/paper.md)."""

    task: str = "stack"
    # `ours@sensor`: the same frozen policy, its online perception on the depth sensor's frames
    # (a depth that works in any view, as the paper's VGGT; stereo needs a pair it can rectify)
    variants: list[str] = field(default_factory=lambda: ["ours", "ours@sensor"])
    # chosen on geometry over the val seeds (tools/view_check.py): 39 cm from cam1, its axis
    # turned 34 degrees, narrower; the cup starts partly outside it in 2 of 20 val scenes
    camera_override: CameraOverride = field(default_factory=lambda: CameraOverride(
        "cam1", (0.40, -0.32, 0.30), (0.10, 0.02, 0.02), 40.0))

    def __post_init__(self) -> None:
        if not self.variants:
            raise ValueError("view_generalisation.variants: name at least one policy variant")


@section("paper")
@dataclass(frozen=True)
class PaperParams:
    """The paper's analyses beyond the task tables (`make paper`, paper/dvc.yaml)."""

    view_generalisation: ViewGeneralisationParams = field(default_factory=ViewGeneralisationParams)


def _overlap(a: range, b: range) -> bool:
    return max(a.start, b.start) < min(a.stop, b.stop)


def _span(r: range) -> str:
    return f"{r.start}..{r.stop - 1}"
