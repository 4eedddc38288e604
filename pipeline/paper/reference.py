"""paper/reference.yaml: the paper's numbers and the tables' layout, read and checked.

A malformed reference (a percentage instead of a fraction, an unknown variant, a claim naming a
row that isn't there, an unknown key) raises ReferenceError naming the field.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from pipeline.stats import split_row

REFERENCE_SCHEMA = "ocra.paper_reference/1"
RATES = ("success", "process_failure", "outcome_failure")
RATE_TITLES = {"success": "Success", "process_failure": "Proc. Fail.", "outcome_failure": "Out. Fail."}
OUTCOME_TITLES = {"process_failure": "process failure", "outcome_failure": "outcome failure"}
# the paper's depth for the default rows; ours stands in for it where its weights can't be had
PAPER_DEPTH = "vggt"
MEASURED = "measured"


class ReferenceError(ValueError):
    """paper/reference.yaml is malformed; the message names the file, the field and the fix."""


class PaperInputError(ValueError):
    """A metrics or trials file the report reads is malformed; the message names the file and key."""


# ----------------------------------------------------------------------------- the reference


@dataclass(frozen=True)
class Evidence:
    """A measured figure the report quotes beside a row where it differs (`evidence:`): what it
    is, the metrics file and the dotted key in it, e.g. metrics/depth/stack.json
    object_median_abs_err_mm."""

    what: str
    metrics: str
    key: str


@dataclass(frozen=True)
class RowRef:
    """One cell of a paper table: what it reads and the paper's number for it."""

    task: str
    row: str  # the row's name inside its table (the claim refers to it)
    variant: str
    metrics: str  # metrics file, relative to the repository root
    trials: str  # trials.json of this variant, relative to the repository root
    paper: float | None  # the paper's success rate; None: not given in our reference
    title: str
    paper_trials: int | None = None
    depth_backend: str | None = None  # None: params.yaml depth.backend
    evidence: tuple[Evidence, ...] = ()  # figures quoted where the row differs (perception, ...)


@dataclass(frozen=True)
class ClaimRef:
    text: str
    better: str
    worse: tuple[str, ...]
    tasks: tuple[str, ...] | None = None  # None: every task of the table


@dataclass(frozen=True)
class TableRef:
    key: str
    title: str
    columns: tuple[str, ...]
    rows: tuple[RowRef, ...]
    claim: ClaimRef | None = None

    @property
    def tasks(self) -> list[str]:
        return list(dict.fromkeys(r.task for r in self.rows))


@dataclass(frozen=True)
class Reference:
    tables: tuple[TableRef, ...]


def default_trials_path(metrics: str, variant: str) -> str:
    """metrics/<folder>/<name>.json -> reports/<folder>/<name>/<variant>/trials.json (evaluate's layout)."""
    p = Path(metrics)
    parts = p.parts
    folder = Path(*parts[1:-1]) if len(parts) > 2 and parts[0] == "metrics" else p.parent
    return str(Path("reports") / folder / p.stem / variant / "trials.json")


def load_reference(path: str | os.PathLike, known_variants: Iterable[str] | None = None,
                   variant_titles: Mapping[str, str] | None = None) -> Reference:
    """Read and check paper/reference.yaml. ``known_variants``: the variant keys a row may name
    (ocra_policy.config.VARIANTS); ``variant_titles``: a row's title where it gives none."""
    path = Path(path)
    if not path.is_file():
        raise ReferenceError(f"{path}: the paper reference is missing (it ships with the repository: "
                             f"restore it with `git checkout -- {path}`)")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ReferenceError(f"{path}: not valid YAML ({e})") from None
    return parse_reference(data, str(path), known_variants, variant_titles)


def parse_reference(data: Any, where: str = "paper/reference.yaml", known_variants: Iterable[str] | None = None,
                    variant_titles: Mapping[str, str] | None = None) -> Reference:
    known = set(known_variants) if known_variants is not None else None
    titles = dict(variant_titles or {})
    top = _mapping(data, where, required=("schema", "tables"), optional=())
    if top["schema"] != REFERENCE_SCHEMA:
        raise ReferenceError(f"{where}: schema: expected {REFERENCE_SCHEMA!r}, got {top['schema']!r}")
    tables_data = top["tables"]
    if not isinstance(tables_data, list) or not tables_data:
        raise ReferenceError(f"{where}: tables: expected a non-empty list of tables")
    tables, keys = [], set()
    for i, t in enumerate(tables_data):
        table = _parse_table(t, f"{where}: tables[{i}]", known, titles)
        if table.key in keys:
            raise ReferenceError(f"{where}: tables[{i}].key: {table.key!r} is used twice")
        keys.add(table.key)
        tables.append(table)
    return Reference(tuple(tables))


def _parse_table(data: Any, where: str, known: set[str] | None, titles: dict[str, str]) -> TableRef:
    t = _mapping(data, where, required=("key", "title", "columns", "rows"), optional=("claim",))
    key, title = _text(t["key"], f"{where}.key"), _text(t["title"], f"{where}.title")
    if not re.fullmatch(r"[a-z0-9_]+", key):
        raise ReferenceError(f"{where}.key: {key!r} must be lower-case letters, digits and '_' (a metrics key)")
    where = f"{where} ({key})"
    columns = t["columns"]
    if (not isinstance(columns, list) or not columns or columns[0] != "success"
            or any(c not in RATES for c in columns) or len(set(columns)) != len(columns)):
        raise ReferenceError(f"{where}.columns: expected a list that starts with success, of {', '.join(RATES)}; "
                             f"got {columns!r}")
    if not isinstance(t["rows"], list) or not t["rows"]:
        raise ReferenceError(f"{where}.rows: expected a non-empty list of rows")
    rows, seen = [], set()
    for i, r in enumerate(t["rows"]):
        row = _parse_row(r, f"{where}.rows[{i}]", known, titles)
        if (row.task, row.row) in seen:
            raise ReferenceError(f"{where}.rows[{i}]: task {row.task!r} row {row.row!r} is listed twice")
        seen.add((row.task, row.row))
        rows.append(row)
    claim = None
    if t.get("claim") is not None:
        claim = _parse_claim(t["claim"], f"{where}.claim", rows)
    return TableRef(key, title, tuple(columns), tuple(rows), claim)


def _parse_row(data: Any, where: str, known: set[str] | None, titles: dict[str, str]) -> RowRef:
    r = _mapping(data, where, required=("task", "row", "variant", "metrics", "paper"),
                 optional=("trials", "title", "paper_trials", "depth_backend", "evidence"))
    task, row = _text(r["task"], f"{where}.task"), _text(r["row"], f"{where}.row")
    for name, value in (("task", task), ("row", row)):
        if not re.fullmatch(r"[a-z0-9_]+", value):
            raise ReferenceError(f"{where}.{name}: {value!r} must be lower-case letters, digits and '_'")
    variant = _text(r["variant"], f"{where}.variant")
    # `ours@sensor`: the variant `ours`, evaluated with another online depth (stages/evaluate.py)
    if known is not None and split_row(variant)[0] not in known:
        raise ReferenceError(f"{where}.variant: unknown variant {variant!r}; known: {', '.join(sorted(known))} "
                             "(each may carry an online depth, e.g. ours@sensor)")
    metrics = _text(r["metrics"], f"{where}.metrics")
    if not metrics.endswith(".json"):
        raise ReferenceError(f"{where}.metrics: expected a .json metrics file, got {metrics!r}")
    paper = r["paper"]
    if paper is not None and (isinstance(paper, bool) or not isinstance(paper, (int, float)) or not 0 <= paper <= 1):
        raise ReferenceError(f"{where}.paper: expected the paper's success rate as a fraction in [0, 1] or null "
                             f"(not given in our reference), got {paper!r}")
    paper_trials = r.get("paper_trials")
    if paper_trials is not None and (isinstance(paper_trials, bool) or not isinstance(paper_trials, int)
                                     or paper_trials < 1):
        raise ReferenceError(f"{where}.paper_trials: expected a positive whole number or null, got {paper_trials!r}")
    trials = _text(r["trials"], f"{where}.trials") if r.get("trials") is not None else default_trials_path(
        metrics, variant)
    title = _text(r["title"], f"{where}.title") if r.get("title") is not None else titles.get(variant, variant)
    depth = _text(r["depth_backend"], f"{where}.depth_backend") if r.get("depth_backend") is not None else None
    return RowRef(task, row, variant, metrics, trials, None if paper is None else float(paper), title,
                  paper_trials, depth, _parse_evidence(r.get("evidence"), f"{where}.evidence"))


def _parse_evidence(data: Any, where: str) -> tuple[Evidence, ...]:
    if data is None:
        return ()
    if not isinstance(data, list):
        raise ReferenceError(f"{where}: expected a list of {{what, metrics, key}}, got {type(data).__name__}")
    out = []
    for i, e in enumerate(data):
        e = _mapping(e, f"{where}[{i}]", required=("what", "metrics", "key"), optional=())
        metrics = _text(e["metrics"], f"{where}[{i}].metrics")
        if not metrics.endswith(".json"):
            raise ReferenceError(f"{where}[{i}].metrics: expected a .json metrics file, got {metrics!r}")
        out.append(Evidence(_text(e["what"], f"{where}[{i}].what"), metrics, _text(e["key"], f"{where}[{i}].key")))
    return tuple(out)


def _parse_claim(data: Any, where: str, rows: list[RowRef]) -> ClaimRef:
    c = _mapping(data, where, required=("text", "better", "worse"), optional=("tasks",))
    names = {r.row for r in rows}
    better = _text(c["better"], f"{where}.better")
    worse = c["worse"]
    if not isinstance(worse, list) or not worse:
        raise ReferenceError(f"{where}.worse: expected a non-empty list of row names")
    for name, field_name in [(better, "better")] + [(w, "worse") for w in worse]:
        if name not in names:
            raise ReferenceError(f"{where}.{field_name}: {name!r} is not a row of this table; rows: "
                                 f"{', '.join(sorted(names))}")
    tasks = c.get("tasks")
    if tasks is not None:
        table_tasks = {r.task for r in rows}
        if not isinstance(tasks, list) or not tasks or any(t not in table_tasks for t in tasks):
            raise ReferenceError(f"{where}.tasks: expected a list of this table's tasks "
                                 f"({', '.join(sorted(table_tasks))}), got {tasks!r}")
        tasks = tuple(tasks)
    return ClaimRef(_text(c["text"], f"{where}.text"), better, tuple(worse), tasks)


def _mapping(data: Any, where: str, required: tuple[str, ...], optional: tuple[str, ...]) -> dict:
    if not isinstance(data, dict):
        raise ReferenceError(f"{where}: expected a mapping, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    if missing:
        raise ReferenceError(f"{where}: missing required key(s) {', '.join(missing)}")
    unknown = sorted(set(data) - set(required) - set(optional))
    if unknown:
        raise ReferenceError(f"{where}: unknown key(s) {', '.join(map(str, unknown))}; known: "
                             f"{', '.join(required + optional)}")
    return data


def _text(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ReferenceError(f"{where}: expected a non-empty string, got {value!r}")
    return value


# ----------------------------------------------------------------------------- inputs
