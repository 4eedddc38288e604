"""The report's three outputs: reports/paper.md, metrics/paper.json and reports/paper.png."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pipeline.paper.cells import FAILS, HOLDS, UNCHECKED, Cell, PaperReport, Rate, TableReport
from pipeline.paper.reference import OUTCOME_TITLES, PAPER_DEPTH, RATE_TITLES


def pct(x: float) -> str:
    return f"{x * 100:.0f}%"


def rate_text(rate: Rate) -> str:
    return f"{pct(rate.value)} ({pct(rate.ci95[0])}-{pct(rate.ci95[1])})"


def failures_text(cell: Cell, limit: int = 3) -> str:
    """e.g. '9x stall (process failure, e.g. "stall: the object was never lifted")'."""
    if not cell.measured:
        return ""
    if not cell.failures:
        return "none" if not cell.failures_note else f"not known ({cell.failures_note})"
    parts = [f"{g.count}x {g.category} ({OUTCOME_TITLES.get(g.outcome, g.outcome)}"
             + ("" if g.example == g.category else f", e.g. \"{g.example}\"") + ")" for g in cell.failures[:limit]]
    rest = sum(g.count for g in cell.failures[limit:])
    if rest:
        parts.append(f"{rest} more")
    text = ", ".join(parts)
    return text + (f" [{cell.failures_note}]" if cell.failures_note else "")


def depth_text(cell: Cell) -> str:
    if cell.ref.depth_backend is None and cell.depth_backend != PAPER_DEPTH:
        return f"{cell.depth_backend} (stands in for {PAPER_DEPTH.upper()})"
    return cell.depth_backend


def _name(cell: Cell) -> str:
    return f"{cell.ref.task} / {cell.ref.title}"


def evidence_text(cell) -> str:
    """The row's quoted figures (its reference `evidence`), e.g. "; measured: depth error on the
    cup 0.63 mm, ...", or nothing."""
    if not cell.evidence:
        return ""
    return "; measured: " + ", ".join(f"{what} {'missing' if v is None else f'{v:.3g}'}" for what, v in cell.evidence)


def where_we_differ(table: TableReport) -> str:
    """The table's differences from the paper, in sentences built from the measured figures."""
    sentences = []
    for c in table.cells:
        if c.disagrees:
            side = "above" if c.ref.paper > c.success.ci95[1] else "below"
            why = failures_text(c)
            sentences.append(f"{_name(c)}: we measure {rate_text(c.success)} over {c.trials} trials, the paper "
                             f"reports {pct(c.ref.paper)}, {side} our 95 % interval; our failures: {why}"
                             f"{evidence_text(c)}.")
    if table.claim:
        for p in table.claim.pairs:
            if p.verdict == FAILS:
                sentences.append(
                    f"On {p.task}, {p.better.ref.title} ({rate_text(p.better.success)}) is not ahead of "
                    f"{p.worse.ref.title} ({rate_text(p.worse.success)}); {p.better.ref.title}'s failures: "
                    f"{failures_text(p.better)}{evidence_text(p.better)}; {p.worse.ref.title}'s: "
                    f"{failures_text(p.worse)}{evidence_text(p.worse)}.")
            elif p.verdict == HOLDS and not p.separated:
                sentences.append(
                    f"On {p.task}, {p.better.ref.title} ({rate_text(p.better.success)}) is ahead of "
                    f"{p.worse.ref.title} ({rate_text(p.worse.success)}) on the point estimates only: "
                    f"the 95 % intervals overlap.")
    if not sentences:
        measured = [c for c in table.cells if c.measured]
        compared = [c for c in measured if c.ref.paper is not None]
        if not measured:
            sentences.append("Nothing measured yet, so nothing to compare.")
        elif not compared:
            sentences.append(f"None of the {len(measured)} measured cell(s) has a paper number in our reference "
                             f"to compare with.")
        else:
            sentences.append(f"No difference in the numbers: the paper's number lies inside our 95 % interval "
                             f"for each of the {len(compared)} measured cell(s) that have one.")
        checked = table.claim.checked if table.claim else []
        if checked:
            sentences.append(f"The claimed ordering holds, with separated intervals, on each of the "
                             f"{len(checked)} comparison(s) we could check.")
    not_run = [c for c in table.cells if not c.measured]
    if not_run:
        reasons: dict[str, list[str]] = {}
        for c in not_run:
            reasons.setdefault(c.status, []).append(c.ref.title)
        listed = "; ".join(f"{status} ({'; '.join(dict.fromkeys(titles))})" for status, titles in reasons.items())
        sentences.append(f"{len(not_run)} of {len(table.cells)} cell(s) not measured: {listed}.")
    return " ".join(sentences)


def render_markdown(report: PaperReport, reference_path: str = "paper/reference.yaml",
                    picture: str = "paper.png") -> str:
    lines = [
        "# Paper reproduction",
        "",
        f"Our closed-loop success rates beside the paper's, read from the metrics files each row names "
        f"(the paper's numbers: `{reference_path}`; \"-\" there means not given in our reference). "
        f"Each rate with its 95 % Wilson interval and trial count. Params tasks: {', '.join(report.tasks)}; "
        f"depth.backend: {report.depth_backend}"
        + (f" (stands in for the paper's {PAPER_DEPTH.upper()}, whose weights can't be had here)."
           if report.depth_backend != PAPER_DEPTH else "."),
        "",
        f"![the tables as bars]({picture})",
        "",
    ]
    for t in report.tables:
        lines += [f"## {t.ref.title}", ""]
        rate_cols = [RATE_TITLES[c] for c in t.ref.columns[1:]]
        head = ["Task", "Method", "Depth", "Success (95% CI)", "Paper", "vs paper", *rate_cols, "Trials",
                "Status", "Failures (measured)"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for c in t.cells:
            paper = "-" if c.ref.paper is None else pct(c.ref.paper)
            if c.ref.paper is not None and c.ref.paper_trials:
                paper += f" ({round(c.ref.paper * c.ref.paper_trials)}/{c.ref.paper_trials})"
            if c.measured:
                vs = {None: "-", True: "**disagrees**", False: "agrees"}[c.disagrees]
                rates = [rate_text(c.rates[k]) for k in t.ref.columns[1:]]
                trials = str(c.trials) + ("" if c.split in (None, "test") else f" ({c.split} split)")
                cells = [rate_text(c.success), paper, vs, *rates, trials]
            else:
                cells = ["not run", paper, "-", *["-"] * len(rate_cols), "-"]
            lines.append("| " + " | ".join([c.ref.task, c.ref.title, depth_text(c), *cells, c.status,
                                            failures_text(c) or "-"]) + " |")
        lines.append("")
        if t.claim:
            lines += [f"**Claim**: {t.claim.claim.text}. **{t.claim.summary()}**.", ""]
            for p in t.claim.pairs:
                if p.verdict == UNCHECKED:
                    missing = [c.ref.title for c in (p.better, p.worse) if not c.measured]
                    lines.append(f"- {p.task}: {p.better.ref.title} vs {p.worse.ref.title}: can't be checked "
                                 f"(not measured: {'; '.join(missing)})")
                else:
                    sep = "intervals separate" if p.separated else "intervals overlap"
                    lines.append(f"- {p.task}: {p.better.ref.title} {pct(p.better.success.value)} vs "
                                 f"{p.worse.ref.title} {pct(p.worse.success.value)}: {p.verdict} ({sep})")
            lines.append("")
        else:
            lines += ["No ordering claimed: the paper's number only.", ""]
        lines += [f"**Where we differ and why**: {where_we_differ(t)}", ""]
    return "\n".join(lines)


def _rounded(ci: tuple[float, float]) -> list[float]:
    return [round(ci[0], 4), round(ci[1], 4)]


def report_metrics(report: PaperReport) -> dict:
    """metrics/paper.json: {table: {cells: {task: {row: {paper, ours, ci95, trials, status, ...}}},
    ordering: {verdict, ...}}}."""
    out: dict[str, Any] = {}
    for t in report.tables:
        cells: dict[str, dict] = {}
        for c in t.cells:
            m = c.measured
            cell = {"paper": c.ref.paper, "ours": c.success.value if m else None,
                    "ci95": _rounded(c.success.ci95) if m else None, "trials": c.trials, "status": c.status,
                    "disagrees": c.disagrees, "depth_backend": c.depth_backend, "metrics": c.ref.metrics,
                    "variant": c.ref.variant}
            if c.ref.paper_trials is not None:
                cell["paper_trials"] = c.ref.paper_trials
            if c.evidence:
                cell["evidence"] = dict(c.evidence)
            for k in t.ref.columns[1:]:
                cell[k] = {"ours": c.rates[k].value if m else None, "ci95": _rounded(c.rates[k].ci95) if m else None}
            if m:
                cell["failures"] = {f"{g.outcome}/{g.category}": g.count for g in c.failures}
            cells.setdefault(c.ref.task, {})[c.ref.row] = cell
        entry: dict[str, Any] = {"cells": cells}
        if t.claim:
            entry["ordering"] = {"claim": t.claim.claim.text, "verdict": t.claim.verdict,
                                 "comparisons": len(t.claim.pairs), "checked": len(t.claim.checked),
                                 "separated": t.claim.separated}
        out[t.ref.key] = entry
    return out


def render_png(report: PaperReport, path: str | os.PathLike) -> Path:
    """Grouped bars per table (our success with its 95 % interval; the paper's number as a black
    diamond; a hatched "not run" bar where a cell was not measured), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from pipeline.store import atomic_path

    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(len(report.tables), 1, figsize=(9, 3.2 * len(report.tables)), dpi=100,
                             squeeze=False)
    for ax, t in zip(axes[:, 0], report.tables, strict=True):
        rows, tasks = list(dict.fromkeys(c.ref.row for c in t.cells)), t.ref.tasks
        width = 0.8 / len(rows)
        for c in t.cells:
            j, colour = rows.index(c.ref.row), colours(rows.index(c.ref.row))
            x = tasks.index(c.ref.task) - 0.4 + width * (j + 0.5)
            if c.measured:
                s = c.success
                ax.bar(x, s.value, width, color=colour, yerr=[[s.value - s.ci95[0]], [s.ci95[1] - s.value]],
                       capsize=3)
            else:
                ax.bar(x, 1.0, width, fill=False, hatch="//", edgecolor=colour, alpha=0.35, linewidth=0.5)
                ax.text(x, 0.03, "not run", rotation=90, ha="center", va="bottom", fontsize=7, color="0.3")
            if c.ref.paper is not None:
                ax.plot(x, c.ref.paper, marker="D", color="black", markersize=6, linestyle="none")
        # one entry per row; a row whose title changes with the task (the depth rows) lists each
        handles = [Patch(color=colours(j), label=" / ".join(dict.fromkeys(c.ref.title for c in t.cells
                                                                           if c.ref.row == row)))
                   for j, row in enumerate(rows)]
        handles.append(Line2D([], [], marker="D", color="black", linestyle="none", label="paper"))
        ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        ax.set_xticks(range(len(tasks)), tasks)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("success")
        ax.set_title(t.ref.title, fontsize=9)
    fig.suptitle(f"ours (bars, 95 % Wilson interval; hatched: not run) against the paper (diamonds); "
                 f"depth.backend: {report.depth_backend}", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.99))
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    plt.close(fig)
    return path
