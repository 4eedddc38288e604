"""The DVC targets `make demo` reproduces: every stage of the tasks in params.yaml
``demo.tasks``, and the stages outside the per-task fan-out (the shared tactile models, ...)
that read no other task's data. ``dvc repro`` of these targets runs what they need and nothing
of the other tasks, so adding a task to `tasks` (for `make paper`) leaves the quick tour as it was.

    python -m stages.demo_targets        # one target per line, e.g. evaluate@stack
"""

from __future__ import annotations

from pathlib import Path

import yaml

from pipeline.config import ParamsError
from pipeline.tasks import demo_tasks, load_tasks


def demo_targets(dvc_yaml: Path = Path("dvc.yaml"), params_path=None) -> list[str]:
    """The demo's targets in dvc.yaml's order: `<stage>@<task>` for a fanned-out stage and each
    demo task, and every other stage whose dependencies name no other task's folder."""
    wanted = demo_tasks(params_path)
    others = set(load_tasks(params_path)) - set(wanted)
    stages = (yaml.safe_load(Path(dvc_yaml).read_text()) or {}).get("stages", {})
    targets = []
    for name, stage in stages.items():
        if "foreach" in stage:
            targets += [f"{name}@{task}" for task in wanted]
            continue
        deps = [str(d if isinstance(d, str) else next(iter(d))) for d in stage.get("deps", [])]
        if not any(part in others for d in deps for part in Path(d).parts):
            targets.append(name)
    return targets


def main() -> None:
    try:
        print("\n".join(demo_targets()))
    except ParamsError as e:
        raise SystemExit(f"error: {e}") from None


if __name__ == "__main__":
    main()
