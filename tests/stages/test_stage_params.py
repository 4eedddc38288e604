"""The train and evaluate stages track a task's own variant list, and every other train param.

A variant added to one task (`train.variants.<task>`) must re-run that task's training and
evaluation alone; a train param left out of dvc.yaml would change models without DVC noticing.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from ocra_train.config import TrainParams

ROOT = Path(__file__).resolve().parents[2]


def _stage_params(stage: str) -> list[str]:
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    return [p for p in stages[stage]["do"]["params"] if isinstance(p, str)]


def test_train_tracks_every_train_param_and_only_its_tasks_variants():
    tracked = _stage_params("train")
    fields = {f.name for f in dataclasses.fields(TrainParams)} - {"variants"}
    assert {f"train.{name}" for name in fields} <= set(tracked), "a train param dvc.yaml does not track"
    assert "train.variants.${key}" in tracked
    assert "train" not in tracked and "train.variants" not in tracked


def test_evaluate_tracks_only_its_tasks_variants():
    tracked = _stage_params("evaluate")
    assert "train.variants.${key}" in tracked
    assert not any(p == "train" or p == "train.variants" for p in tracked)
