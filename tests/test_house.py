"""The house's shape (docs/developing.md): one-way doors between the rooms, no import circles,
dvc.yaml's code deps cover what each stage imports, and the size limits (module ~400 lines,
function ~80). The import graph is read from the source (every `import` statement, lazy ones
inside functions included), so nothing is imported to check it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ("pipeline", "sim", "ocra_policy", "ocra_train", "deploy", "stages", "ocra")
BENCH_ROOM = "ocra.bench"

# room -> the rooms it may import (itself always). The bench room (ocra/bench/) and the CLI
# (ocra/commands/) sit on top; the bench room may import any room, and only the CLI imports it.
DOORS: dict[str, set[str]] = {
    "pipeline": set(),
    "sim": {"pipeline"},
    "ocra_policy": {"pipeline"},
    "ocra_train": {"pipeline", "ocra_policy"},
    "deploy": {"pipeline", "ocra_policy"},
    "stages": {"pipeline", "sim", "ocra_policy", "ocra_train", "deploy"},
    "ocra": {"pipeline", "sim", "ocra_policy", "ocra_train", "deploy", "stages"},
    BENCH_ROOM: {"pipeline", "sim", "ocra_policy", "ocra_train", "deploy", "stages", "ocra"},
}
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for room in ROOMS for p in sorted((ROOT / room).rglob("*.py"))}


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module a dotted import name lands in (a name imported from a module counts
    as that module), or None for third-party imports."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(path: Path) -> list[tuple[str, str, int]]:
    """(project module, imported name, line) for every import statement in `path`."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(m, a.name, node.lineno) for a in node.names if (m := _resolve(a.name))]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                m = _resolve(f"{node.module}.{a.name}")
                if m:
                    out.append((m, a.name, node.lineno))
    return out


def import_graph() -> dict[str, set[str]]:
    return {m: {t for t, _, _ in _imports(p)} - {m} for m, p in MODULES.items()}


def _room(module: str) -> str:
    return BENCH_ROOM if module == BENCH_ROOM or module.startswith(BENCH_ROOM + ".") else module.split(".")[0]


def _closure(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph.get(m, ()))
    return seen


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle as a list of modules (first == last), or None."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def door_violations() -> list[str]:
    """One line per import that goes against the doors: a room importing above its doors, anything
    but the CLI beside it importing the bench room, anyone importing a stage's private name."""
    bad: dict[str, None] = {}  # ordered set: one line per (module, target)
    for m, p in MODULES.items():
        room = _room(m)
        for target, name, line in _imports(p):
            where = f"{p.relative_to(ROOT)}:{line} imports {target}"
            troom = _room(target)
            if troom == BENCH_ROOM:
                if room != BENCH_ROOM and not m.startswith("ocra.commands."):
                    bad[f"{where}: only the CLI imports the bench room"] = None
            elif troom != room and troom not in DOORS[room]:
                bad[f"{where}: {room}/ may import only {sorted(DOORS[room]) or 'nothing above it'}"] = None
            if target.startswith("stages.") and target != m and name.startswith("_"):
                bad[f"{where}.{name}: a stage's private function (move what is shared down)"] = None
    return list(bad)


def test_the_checks_catch_a_circle_and_a_wrong_door():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert "deploy" not in DOORS["ocra_train"] and "ocra_train" not in DOORS["deploy"]


def test_the_manifest_version_is_the_package_version():
    import ocra
    from pipeline.store import ocra_version

    assert ocra_version() == ocra.__version__


def test_no_import_circles():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_imports_go_through_the_doors():
    bad = door_violations()
    assert not bad, "\n".join(bad)


def test_depth_and_masks_backends_import_the_base_not_each_other():
    graph = import_graph()
    for kind, backends in (("depth", ("stereo", "vggt", "scale")), ("masks", ("classical", "grounded_sam2"))):
        assert f"pipeline.{kind}.base" in MODULES
        for b in backends:
            deps = graph[f"pipeline.{kind}.{b}"]
            assert f"pipeline.{kind}.base" in deps, (kind, b)
            assert not deps & {f"pipeline.{kind}.backends", *(f"pipeline.{kind}.{o}" for o in backends if o != b)}


# Modules whose change cannot change a stage's numbers (plumbing: params loading, the process
# pool, progress bars, manifests, the task registry's lookup) and the version constant's package.
PLUMBING = {"pipeline.config", "pipeline.executor", "pipeline.executor_base", "pipeline.ray_executor",
            "pipeline.progress", "pipeline.store", "pipeline.tasks", "pipeline.validate", "ocra"}


# The stages whose deps are checked (all of them): a change to any code they import (other than
# plumbing) re-runs them, and DVC's hashes then decide what downstream re-runs.
CHECKED_STAGES = ("simulate", "tactile_corpus", "depth", "masks", "clouds", "trajectories", "tactile_flow", "tactile_forces", "tactile_force_model",
                  "tactile_pretrain", "weight_separation", "dataset", "train", "export", "evaluate", "export_lerobot", "quality")


def _stage_code_deps() -> list[tuple[str, str, list[str]]]:
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    out = []
    for name, st in stages.items():
        body = st.get("do", st)
        cmd = body["cmd"]
        if name not in CHECKED_STAGES:
            continue
        module = cmd.split()[2]
        deps = [d for d in body.get("deps", []) if isinstance(d, str) and not d.startswith(("data/", "models/", "$"))]
        out.append((name, module, deps))
    assert sorted(n for n, _, _ in out) == sorted(CHECKED_STAGES), "a checked stage left dvc.yaml"
    return out


@pytest.mark.parametrize("stage,module,deps", _stage_code_deps(), ids=lambda v: v if isinstance(v, str) else "")
def test_dvc_deps_cover_the_code_a_stage_imports(stage, module, deps):
    covered = [d.rstrip("/") for d in deps]
    missing = []
    for m in sorted(_closure(import_graph(), module) - PLUMBING):
        rel = MODULES[m].relative_to(ROOT).as_posix()
        if not any(rel == d or rel.startswith(d + "/") for d in covered):
            missing.append(rel)
    assert not missing, f"dvc.yaml stage {stage}: deps miss code it imports: {missing}"


def _too_long() -> list[str]:
    bad = []
    for room in ("pipeline", "sim", "ocra_policy", "ocra_train", "deploy", "stages", "ocra"):
        for p in sorted((ROOT / room).rglob("*.py")):
            text = p.read_text()
            rel = p.relative_to(ROOT)
            if (n := text.count("\n")) > MAX_MODULE_LINES:
                bad.append(f"{rel}: {n} lines (limit {MAX_MODULE_LINES})")
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    length = node.end_lineno - node.lineno + 1
                    if length > MAX_FUNCTION_LINES:
                        bad.append(f"{rel}:{node.lineno} {node.name}: {length} lines (limit {MAX_FUNCTION_LINES})")
    return bad


def test_modules_and_functions_stay_small():
    bad = _too_long()
    assert not bad, "\n".join(bad)
