"""The report's cells and claims: our rates, intervals, statuses and failure reasons beside the
paper's numbers, read from the metrics and trials files the reference names."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.paper.reference import MEASURED, RATES, ClaimRef, PaperInputError, Reference, RowRef, TableRef
from pipeline.stats import wilson_interval


def read_json(path: Path) -> Any | None:
    """A JSON file's content, None when it does not exist; a clear error when it is not JSON."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise PaperInputError(f"{path}: not valid JSON ({e}); re-run the stage that writes it") from None


# One failed trial's line in evaluate's report (stages/evaluate.py table_markdown)
FAILURE_LINE = re.compile(r"^- (?P<variant>\S+) trial (?P<index>\d+) \(seed (?P<seed>-?\d+)\): "
                          r"(?P<outcome>process_failure|outcome_failure): (?P<reason>.*)$")


@dataclass(frozen=True)
class ReportedFailures:
    """A variant's failed trials as evaluate's report lists them, read where its trials.json is
    not on disk: the report (reports/<folder>/<name>.md) is kept in git, trials.json in DVC's
    cache, so a clone without the cache still has every failure's reason."""

    source: str
    failed: tuple[dict, ...]


def report_path(trials: str) -> str:
    """reports/<folder>/<name>/<variant>/trials.json -> reports/<folder>/<name>.md (evaluate's layout)."""
    return str(Path(trials).parent.parent.with_suffix(".md"))


def failures_from_report(text: str, variant: str) -> tuple[dict, ...] | None:
    """The failed trials of ``variant`` in an evaluate report's "Failures:" list, in order; None
    when the report has no such list (a skipped task's report)."""
    lines = text.splitlines()
    if "Failures:" not in lines:
        return None
    found = (FAILURE_LINE.match(line) for line in lines[lines.index("Failures:") + 1:])
    return tuple({"outcome": m["outcome"], "reason": m["reason"], "seed": int(m["seed"])}
                 for m in found if m and m["variant"] == variant)


def _trials_or_report(root: Path, trials: str, variant: str) -> Any | None:
    content = read_json(root / trials)
    if content is not None:
        return content
    report = report_path(trials)
    if not (root / report).is_file():
        return None
    failed = failures_from_report((root / report).read_text(), variant)
    return None if failed is None else ReportedFailures(report, failed)


def read_inputs(reference: Reference, root: str | os.PathLike = ".") -> tuple[dict[str, Any], dict[str, Any]]:
    """Every metrics file and trials.json the reference names: path -> content (None: missing;
    a ReportedFailures where only the evaluate report that lists the variant's failures is there)."""
    root = Path(root)
    rows = [r for t in reference.tables for r in t.rows]
    names = [r.metrics for r in rows] + [e.metrics for r in rows for e in r.evidence]
    metrics = {m: read_json(root / m) for m in dict.fromkeys(names)}
    variants = {r.trials: r.variant for r in rows}
    trials = {p: _trials_or_report(root, p, v) for p, v in variants.items()}
    return metrics, trials


# ----------------------------------------------------------------------------- cells


@dataclass(frozen=True)
class Rate:
    value: float
    ci95: tuple[float, float]


@dataclass(frozen=True)
class FailureGroup:
    outcome: str  # process_failure | outcome_failure
    category: str  # the reason's leading category, e.g. "stall"
    count: int
    example: str  # one full reason of the group


@dataclass(frozen=True)
class Cell:
    ref: RowRef
    status: str
    depth_backend: str
    rates: dict[str, Rate] = field(default_factory=dict)
    trials: int | None = None
    split: str | None = None
    failures: tuple[FailureGroup, ...] = ()
    failures_note: str = ""  # why the breakdown is missing or doubtful
    evidence: tuple[tuple[str, float | None], ...] = ()  # (what, value) of the row's `evidence`; None: missing

    @property
    def measured(self) -> bool:
        return self.status == MEASURED

    @property
    def success(self) -> Rate | None:
        return self.rates.get("success")

    @property
    def paper_ci95(self) -> tuple[float, float] | None:
        """The paper's own 95 % Wilson interval, where the reference gives its trial count."""
        n = self.ref.paper_trials
        if n is None or self.ref.paper is None:
            return None
        return wilson_interval(int(round(self.ref.paper * n)), n)

    @property
    def disagrees(self) -> bool | None:
        """The paper's number outside our 95 % interval and, where the paper's trial count is
        known, ours outside the paper's interval too (10/10 spans 72-100 %: 18/20 is no
        disagreement with it); None when there is nothing to compare."""
        if not self.measured or self.ref.paper is None:
            return None
        lo, hi = self.success.ci95
        outside_ours = not (lo - 1e-9 <= self.ref.paper <= hi + 1e-9)
        theirs = self.paper_ci95
        if theirs is None:
            return outside_ours
        return outside_ours and not (theirs[0] - 1e-9 <= self.success.value <= theirs[1] + 1e-9)


def reason_category(reason: str) -> str:
    """A reason's leading category: the text before its first ':', '(' or ',' ("stall: the
    object was never lifted" -> "stall"; "collision (gripper force 76 N, ...)" -> "collision")."""
    head = re.split(r"[:(,]", reason, maxsplit=1)[0].strip()
    return head or reason.strip() or "no reason given"


def failure_breakdown(trials: Any, where: str) -> tuple[FailureGroup, ...]:
    """The failed trials of a trials.json grouped by (outcome, reason category), most frequent first."""
    if not isinstance(trials, list):
        raise PaperInputError(f"{where}: expected a list of trials, got {type(trials).__name__}")
    groups: dict[tuple[str, str], list[str]] = {}
    for i, t in enumerate(trials):
        if not isinstance(t, dict) or "outcome" not in t or "reason" not in t:
            raise PaperInputError(f"{where}: trial {i}: expected a mapping with 'outcome' and 'reason'")
        if t["outcome"] == "success":
            continue
        reason = str(t["reason"])
        groups.setdefault((str(t["outcome"]), reason_category(reason)), []).append(reason)
    order = sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0]))
    return tuple(FailureGroup(o, c, len(reasons), reasons[0]) for (o, c), reasons in order)


def _rate(entry: dict, key: str, trials: int, where: str) -> Rate:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise PaperInputError(f"{where}.{key}: expected a fraction in [0, 1], got {value!r}")
    count = round(value * trials)
    if abs(count / trials - value) > 1e-3:
        raise PaperInputError(f"{where}.{key}: {value} is not a whole number of {trials} trials")
    return Rate(float(value), wilson_interval(count, trials))


def build_cell(ref: RowRef, tasks: Iterable[str], metrics: Any, trials: Any, depth_backend: str) -> Cell:
    """One cell from the row's metrics file content (None: missing) and its trials.json content.
    ``tasks``: params.yaml's tasks; ``depth_backend``: params.yaml depth.backend."""
    depth = ref.depth_backend or depth_backend
    if ref.task not in set(tasks):
        return Cell(ref, f"not run: task {ref.task} is not in params.yaml tasks", depth)
    if metrics is None:
        return Cell(ref, f"not run: {ref.metrics} missing", depth)
    if not isinstance(metrics, dict):
        raise PaperInputError(f"{ref.metrics}: expected a mapping of variants, got {type(metrics).__name__}")
    if "skipped" in metrics:
        return Cell(ref, f"skipped: {metrics['skipped']}", depth)
    if ref.variant not in metrics:
        return Cell(ref, f"not run: {ref.metrics} has no variant {ref.variant}", depth)
    entry, where = metrics[ref.variant], f"{ref.metrics}: {ref.variant}"
    if not isinstance(entry, dict):
        raise PaperInputError(f"{where}: expected a mapping of rates, got {type(entry).__name__}")
    if "skipped" in entry:
        return Cell(ref, f"skipped: {entry['skipped']}", depth)
    n = entry.get("trials")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise PaperInputError(f"{where}.trials: expected a positive whole number, got {n!r}")
    rates = {k: _rate(entry, k, n, where) for k in RATES}
    if trials is None:
        failures, note = (), f"{ref.trials} missing"
    elif isinstance(trials, ReportedFailures):
        failures = failure_breakdown(list(trials.failed), trials.source)
        failed = n - round(rates["success"].value * n)
        note = ("" if len(trials.failed) == failed else f"{trials.source} lists {len(trials.failed)} failed "
                f"trials of {ref.variant}, {ref.metrics} counts {failed}")
    else:
        failures = failure_breakdown(trials, ref.trials)
        note = "" if len(trials) == n else f"{ref.trials} holds {len(trials)} trials, {ref.metrics} counts {n}"
    return Cell(ref, MEASURED, str(entry.get("depth_backend", depth)), rates, n, entry.get("split"),
                failures, note)


# ----------------------------------------------------------------------------- claims


HOLDS, FAILS, UNCHECKED = "holds", "does not hold", "can't be checked"


@dataclass(frozen=True)
class PairVerdict:
    task: str
    better: Cell
    worse: Cell
    verdict: str  # holds | does not hold | can't be checked
    separated: bool | None  # better's interval entirely above worse's; None when not checked


@dataclass(frozen=True)
class ClaimVerdict:
    claim: ClaimRef
    pairs: tuple[PairVerdict, ...]

    @property
    def verdict(self) -> str:
        kinds = {p.verdict for p in self.pairs}
        if FAILS in kinds:
            return FAILS
        return HOLDS if kinds == {HOLDS} else UNCHECKED

    @property
    def checked(self) -> list[PairVerdict]:
        return [p for p in self.pairs if p.verdict != UNCHECKED]

    @property
    def separated(self) -> int:
        return sum(1 for p in self.pairs if p.separated)

    def summary(self) -> str:
        checked, n = len(self.checked), len(self.pairs)
        if not checked:
            return f"can't be checked: none of its {n} comparison(s) has both cells measured"
        held = sum(1 for p in self.pairs if p.verdict == HOLDS)
        text = f"{self.verdict}: ahead on {held} of {checked} measured comparison(s)"
        if checked < n:
            text += f" ({n - checked} of {n} can't be checked: cells not run)"
        return text + f"; the 95 % intervals separate on {self.separated} of {checked}"


def judge_claim(claim: ClaimRef, cells: list[Cell]) -> ClaimVerdict:
    """The claim on our point estimates: better's success above each worse's, task by task."""
    by_key = {(c.ref.task, c.ref.row): c for c in cells}
    tasks = claim.tasks or list(dict.fromkeys(c.ref.task for c in cells))
    pairs = []
    for task in tasks:
        better = by_key.get((task, claim.better))
        if better is None:
            continue
        for w in claim.worse:
            worse = by_key.get((task, w))
            if worse is None:
                continue
            if not (better.measured and worse.measured):
                pairs.append(PairVerdict(task, better, worse, UNCHECKED, None))
                continue
            b, o = better.success, worse.success
            verdict = HOLDS if b.value > o.value else FAILS
            pairs.append(PairVerdict(task, better, worse, verdict, b.ci95[0] > o.ci95[1]))
    return ClaimVerdict(claim, tuple(pairs))


# ----------------------------------------------------------------------------- the report


@dataclass(frozen=True)
class TableReport:
    ref: TableRef
    cells: tuple[Cell, ...]
    claim: ClaimVerdict | None


@dataclass(frozen=True)
class PaperReport:
    tables: tuple[TableReport, ...]
    tasks: tuple[str, ...]
    depth_backend: str


def evidence_values(ref: RowRef, metrics: Mapping[str, Any]) -> tuple[tuple[str, float | None], ...]:
    """The row's `evidence` figures from the metrics files read: (what, value), None where the
    file or the dotted key is missing or not a number."""
    out = []
    for e in ref.evidence:
        value: Any = metrics.get(e.metrics)
        for part in e.key.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        out.append((e.what, float(value) if number else None))
    return tuple(out)


def build_report(reference: Reference, tasks: Iterable[str], depth_backend: str,
                 metrics: Mapping[str, Any], trials: Mapping[str, Any]) -> PaperReport:
    """Every table's cells and claim. ``metrics`` / ``trials``: path -> content (None: missing),
    as read_inputs returns them."""
    tasks = tuple(tasks)
    tables = []
    for t in reference.tables:
        cells = tuple(replace(build_cell(r, tasks, metrics.get(r.metrics), trials.get(r.trials), depth_backend),
                              evidence=evidence_values(r, metrics)) for r in t.rows)
        tables.append(TableReport(t, cells, judge_claim(t.claim, list(cells)) if t.claim else None))
    return PaperReport(tuple(tables), tasks, depth_backend)
