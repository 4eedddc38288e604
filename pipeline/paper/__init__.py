"""The paper-reproduction report: our closed-loop rates beside the paper's, table by table.

Reads paper/reference.yaml (the paper's numbers and the tables' layout; docs/paper.md), the
metrics files its rows name ({variant: {success, process_failure, outcome_failure, trials,
split, ci95}}, what stages/evaluate.py writes) and each measured row's trials.json (outcome and
reason per trial; where it is not on disk, the failures its evaluate report lists, which git keeps).
It runs nothing: every figure comes from a file a stage wrote.

Per row (a "cell": one task and one method):
- status: ``measured``; ``not run: task <t> is not in params.yaml tasks``; ``not run: <file>
  missing``; ``not run: <file> has no variant <v>``; ``skipped: <why>`` (a metrics file, or one
  variant of it, that says {"skipped": why});
- our rates with their 95 % Wilson intervals (pipeline.stats) and the trial count;
- whether the paper's number lies outside our interval (``disagrees``);
- the failures measured: the failed trials grouped by outcome and by the reason's leading
  category (the text before its first ':', '(' or ',').
- the row's `evidence`: measured figures it names (a metrics file and a dotted key), quoted
  where the row differs.
Per table: whether the paper's ordering (the claim) holds on our point estimates, whether the
intervals separate, and a "where we differ" paragraph built from those figures only.

Pure functions, no CLI: stages/paper.py reads params.yaml, calls these and writes the outputs.
Modules: reference (paper/reference.yaml), cells (cells, claims, the report), render (markdown,
JSON, PNG).
"""

from pipeline.paper.cells import Cell, PaperReport, build_report, failure_breakdown, read_inputs, reason_category
from pipeline.paper.reference import (
                                      REFERENCE_SCHEMA,
                                      PaperInputError,
                                      Reference,
                                      ReferenceError,
                                      load_reference,
                                      parse_reference,
)
from pipeline.paper.render import failures_text, render_markdown, render_png, report_metrics, where_we_differ

__all__ = ["REFERENCE_SCHEMA", "Cell", "PaperInputError", "PaperReport", "Reference", "ReferenceError",
           "build_report", "failure_breakdown", "failures_text", "load_reference", "parse_reference", "read_inputs",
           "reason_category", "render_markdown", "render_png", "report_metrics", "where_we_differ"]
