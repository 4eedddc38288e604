"""DVC stage `rigs`: each world's stage metrics per rig, beside perception's targets on any rig.

    python -m stages.rigs             # from the repository root (`dvc repro -s rigs`)

Reads params.yaml `tasks` (a task that shares another's world and sets `simulate.rig`,
`simulate.cameras` or `simulate.randomise.*` in its `params:` is that world on another rig) and
metrics/{depth,masks,clouds,trajectories,evaluate}/<task>.json. Runs nothing. Writes
reports/rigs.md (one table per world: the figures, each target's ✔ or ✘, Ours' success with
its interval) and metrics/rigs.json ({world: {rows, checks}}; pipeline/rigs.py).
"""

from __future__ import annotations

import sys
from dataclasses import asdict
from pathlib import Path

from pipeline import rigs, store
from pipeline.config import ParamsError, load_section
from pipeline.tasks import load_tasks

REPORT_MD = Path("reports/rigs.md")
METRICS = Path("metrics/rigs.json")
HEADER = """# Perception and closed loop per rig

Written by `python -m stages.rigs` from the stages' metrics (docs/sim.md, "Rig presets" and
"Randomised scenes"). Targets (✔/✘): on a rig that isn't the nominal pair, the object's depth
median error <= 5 mm and valid on >= 80 % of its pixels; on every rig, a body point's median error
<= 3 mm and the end point's median drift <= 5 mm; Ours' success not below the nominal rig's
95 % interval. Truth is read by the metrics only, as everywhere.

"""


def run(root: Path = Path(".")) -> dict:
    tasks = load_tasks()
    depth = load_section("depth").backend
    out, parts = {}, [HEADER]
    for world, names in rigs.rig_groups(tasks).items():
        rows = rigs.rig_rows(tasks, names, root / "metrics", default_depth=depth)
        parts.append(rigs.render_markdown(world, rows))
        out[world] = {"rows": [asdict(r) for r in rows], "checks": rigs.checks(rows)}
    if not out:
        parts.append("No world is run on more than one rig in params.yaml `tasks`.\n")
    with store.atomic_path(root / REPORT_MD) as tmp:
        tmp.write_text("\n".join(parts))
    store.write_json_metrics(root / METRICS, out)
    return out


def main() -> None:
    try:
        out = run()
    except (ParamsError, rigs.RigsInputError) as e:
        raise SystemExit(f"error: {e}") from None
    failed = [f"{c['task']} {c['figure']}" for w in out.values() for c in w["checks"] if c["ok"] is False]
    print(f"{REPORT_MD}: {len(out)} world(s); targets missed: {', '.join(failed) or 'none'}", file=sys.stderr)


if __name__ == "__main__":
    main()
