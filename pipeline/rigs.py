"""One world's perception and closed loop on each of its rigs, from the metrics (reports/rigs.md).

A task that shares another's world and differs only in its cameras, lights, textures or clutter
(`tasks.<task>.params` `simulate.rig` / `simulate.randomise.*`, e.g. stack_converging and
stack_randomised beside stack) is that world on another rig. Their stages write their own
metrics, so DVC keeps every stage's figures per rig; this module puts them side by side with the
targets perception is held to on any rig (issue 19):

- depth on the manipulated object: median error <= 5 mm and valid on >= 80 % of its pixels (on
  converging rigs);
- trajectories: a body point's median translation error <= 3 mm, end-point drift median <= 5 mm
  (on every rig);
- closed loop: Ours' success within the interval of the world's nominal rig.

No stage's figures are recomputed here: a figure a task has no metrics for reads "-"; a metrics
file that is there but broken is an error naming it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from pipeline.tasks import TaskSpec

# (stage, key, column, limit, sense, applies to): sense "max" = at most, "min" = at least;
# applies to "converging" = rigs that aren't the nominal parallel pair, "all" = every rig
FIGURES = (
    ("depth", "object_median_abs_err_mm", "object depth err mm", 5.0, "max", "converging"),
    ("depth", "object_valid_fraction", "object depth valid", 0.8, "min", "converging"),
    ("masks", "iou_manipulated", "mask IoU", None, None, None),
    ("clouds", "chamfer_mm", "cloud chamfer mm", None, None, None),
    ("trajectories", "body_point_err_mm_median", "body point err mm", 3.0, "max", "all"),
    ("trajectories", "drift_mm_median", "drift median mm", 5.0, "max", "all"),
)
RIG_KEYS = ("simulate.rig", "simulate.cameras")  # task params that say its rig differs (and simulate.randomise.*)


@dataclass(frozen=True)
class RigRow:
    task: str
    rig: str  # "parallel", "converging", "randomised: rig, lights, ..."
    depth: str  # the depth backend its perception ran
    figures: dict  # column -> value or None
    success: float | None  # Ours' success
    ci95: tuple[float, float] | None


def rig_label(spec: TaskSpec) -> str:
    """What a task's params make of its world's rig."""
    p = spec.params or {}
    drawn = [k.split(".")[-1] for k, v in p.items() if k.startswith("simulate.randomise.") and v is True]
    if drawn:
        return "randomised: " + ", ".join(drawn)
    if p.get("simulate.cameras"):
        return "own cameras"
    return str(p.get("simulate.rig") or "parallel")


def _on_own_rig(spec: TaskSpec) -> bool:
    return any(k in RIG_KEYS or k.startswith("simulate.randomise.") for k in spec.params or {})


def rig_groups(tasks: Mapping[str, TaskSpec]) -> dict[str, list[str]]:
    """World -> the task named after it (the nominal rig) and the tasks that run it on another
    rig, for worlds that have any. A task of the same world that changes perception only (one
    camera, sensor depth) is not a rig and is left out."""
    out = {}
    for name, spec in tasks.items():
        world = spec.world or name
        if spec.source == "sim" and _on_own_rig(spec) and world in tasks and not _on_own_rig(tasks[world]):
            out.setdefault(world, [world]).append(name)
    return out


class RigsInputError(ValueError):
    """A metrics file the report reads is not JSON of the stages' shape; the message names it."""


def _read(path: Path) -> dict:
    """A stage's metrics, or {} where that stage has not run for the task (its figures read "-")."""
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, json.JSONDecodeError) as e:
        raise RigsInputError(f"{path}: not readable as JSON ({e}); re-run the stage that writes it") from None
    if not isinstance(doc, dict):
        raise RigsInputError(f"{path}: expected a JSON object of figures, got {type(doc).__name__}")
    return doc


def rig_rows(tasks: Mapping[str, TaskSpec], names: list[str], metrics: Path = Path("metrics"),
             variant: str = "ours", default_depth: str = "stereo") -> list[RigRow]:
    rows = []
    for name in names:
        got = {stage: _read(metrics / stage / f"{name}.json") for stage in {f[0] for f in FIGURES} | {"evaluate"}}
        figures = {col: got[stage].get(key) for stage, key, col, *_ in FIGURES}
        ev = got["evaluate"].get(variant) or {}
        ci = (ev.get("ci95") or {}).get("success")
        depth = str((tasks[name].params or {}).get("depth.backend", default_depth))
        rows.append(RigRow(name, rig_label(tasks[name]), depth, figures, ev.get("success"), tuple(ci) if ci else None))
    return rows


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3g}"


def checks(rows: list[RigRow]) -> list[dict]:
    """Every target that applies to a row: {task, rig, figure, value, limit, ok}; and the closed
    loop's: within the first (nominal) row's interval."""
    out = []
    for i, r in enumerate(rows):
        for _, _, col, limit, sense, applies in FIGURES:
            if limit is None or (applies == "converging" and i == 0):
                continue
            v = r.figures.get(col)
            ok = None if v is None else (v <= limit if sense == "max" else v >= limit)
            out.append({"task": r.task, "rig": r.rig, "figure": col, "value": v, "limit": limit, "ok": ok})
        if i and rows[0].ci95 and r.success is not None:
            lo, hi = rows[0].ci95
            # within the nominal rig's interval, or above it
            out.append({"task": r.task, "rig": r.rig, "figure": "success", "value": r.success,
                        "limit": [lo, hi], "ok": bool(r.success >= lo)})
    return out


def render_markdown(world: str, rows: list[RigRow], variant: str = "ours") -> str:
    marks = {(c["task"], c["figure"]): " ✔" if c["ok"] else " ✘" for c in checks(rows) if c["ok"] is not None}
    cols = [f[2] for f in FIGURES]
    head = ["task", "rig", "depth", *cols, f"{variant} success (95 % CI)"]
    lines = [f"### {world}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [_fmt(r.figures.get(col)) + marks.get((r.task, col), "") for col in cols]
        succ = "-" if r.success is None else f"{100 * r.success:.0f} %"
        if r.success is not None and r.ci95:
            succ += f" ({100 * r.ci95[0]:.0f}-{100 * r.ci95[1]:.0f})" + marks.get((r.task, "success"), "")
        lines.append("| " + " | ".join([r.task, r.rig, r.depth, *cells, succ]) + " |")
    return "\n".join(lines) + "\n"
