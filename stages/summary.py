"""`make demo`'s closing summary: what the pipeline produced, read from data/ and metrics/.

It only reads: every number printed comes from a metrics file that a stage wrote in this run
(or an earlier one DVC restored), so the summary can never disagree with `dvc metrics show`.
"""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from ocra_policy.config import VARIANT_TITLES
from pipeline.tasks import load_tasks, raw_dir
from pipeline.validate import validate


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "skipped (no truth)"
    return str(v)


def main() -> None:
    console = Console()
    tasks = load_tasks()
    t = Table(title="raw episodes")
    for col in ("task", "source", "episodes", "valid"):
        t.add_column(col)
    for name, spec in tasks.items():
        folder = raw_dir(name)
        if not folder.exists():
            t.add_row(name, spec.source, "-", "not produced")
            continue
        report = validate(folder)
        t.add_row(name, spec.source, str(report.checked_episodes), "yes" if report.ok else f"{len(report.problems)} problem(s)")
    console.print(t)
    for path in sorted(Path("metrics").rglob("*.json")):
        data = json.loads(path.read_text())
        mt = Table(title=str(path))
        mt.add_column("figure")
        mt.add_column("value", justify="right")
        for k, v in _flatten(data).items():
            mt.add_row(k, _fmt(v))
        console.print(mt)
    for task in tasks:
        table = closed_loop_table(task)
        if table is not None:
            console.print(table)


def closed_loop_table(task: str) -> Table | None:
    """The paper's Success / Proc. Fail. / Out. Fail. table of one task, last in the summary."""
    path = Path("metrics") / "evaluate" / f"{task}.json"
    if not path.is_file():
        return None
    t = Table(title=f"closed loop: {task} (reports/evaluate/{task}.md, videos in reports/evaluate/{task}/)")
    for col in ("Method", "Success", "Proc. Fail.", "Out. Fail.", "Trials"):
        t.add_column(col, justify="left" if col == "Method" else "right")
    for variant, m in json.loads(path.read_text()).items():
        t.add_row(VARIANT_TITLES.get(variant, variant), f"{m['success']:.0%}", f"{m['process_failure']:.0%}",
                  f"{m['outcome_failure']:.0%}", str(m["trials"]))
    return t


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        elif not isinstance(v, list):
            out[key] = v
    return out


if __name__ == "__main__":
    main()
