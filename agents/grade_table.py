"""The grade table: policies (or seeds) graded against BCD over scenarios, computed and formatted in one place.

``evaluate.py`` (its report's summary, ``summary.json``/``summary.csv`` and the lines it prints),
``train.py --seeds`` (:mod:`agents.seeds`: the seeds graded on a suite and the held-out grade),
``scripts/ensemble_table.py`` and ``scripts/fresh_draws.py`` (through ``evaluate.py --suite DIR``) all
build their rows with :func:`grade_row` and write them with :func:`markdown_table`, :func:`row_line` or
:func:`csv_table`.

A row is one policy (or one seed's agent) played once on each of N scenarios. Its inputs are each
scenario's ratio of the policy's ASSE to BCD's (None where there is none: BCD's ASSE is zero, or BCD
failed) and whether the plan is feasible; a policy that failed to plan a scenario counts there as an
infeasible plan. **A grade is only given to a feasible plan**: the ratios of infeasible plans never
enter a mean, a median, an IQM or the worst. A row is a plain dict, as ``summary.json`` keeps it:

* ``scenarios``: N; ``failed``: scenarios the policy could not plan; ``feasible``: its feasible plans
  and ``feasible_fraction`` their share of N; ``graded``: the feasible plans that have a ratio;
* ``mean_ratio``, ``median_ratio``, ``iqm_ratio`` (the interquartile mean, :func:`agents.stats.iqm`)
  of the graded ratios, with ``iqm_ci``, the IQM's percentile-bootstrap 95 % interval over the graded
  scenarios (:func:`agents.stats.summarize`; None under 2 of them), all None without a graded plan;
* ``worst``: the lowest graded ratio and the scenario it is on (``{"scenario", "ratio"}``, or None);
* ``score``: the mean over all N scenarios of the graded ratio, 0 for an infeasible plan (model
  selection's score, :class:`agents.evaluation.SuiteGrade`).

**Slices.** Over scenarios that differ in K or Gamma (the wide suites), :func:`slice_rows` gives the same rows per
slice (:data:`SLICINGS`: by K, and by Gamma in 10 dB bins), and :func:`sliced_table` writes them in one table.

Over several seeds (rows of one kind of agent on the same scenarios), :func:`over_seeds` gives the mean,
min and max of the seeds' scores and the IQM of all (seed, scenario) scores with its stratified bootstrap
95 % interval (:func:`agents.stats.summarize_tasks`); :func:`over_seeds_line` says it in one line.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .evaluation import SuiteGrade
from .stats import SeedSummary, iqm, summarize, summarize_tasks

__all__ = ["ROW_KEYS", "CSV_COLUMNS", "TABLE_NOTE", "grade_row", "row_of_grade", "rows_of_metrics", "ranked",
           "markdown_table", "csv_table", "row_line", "over_seeds", "over_seeds_line", "pct", "SLICINGS", "gamma_bin",
           "slice_groups", "slice_rows", "sliced_table"]

#: a row's keys (see the module docstring), in the order summary.json writes them
ROW_KEYS = ("scenarios", "failed", "feasible", "feasible_fraction", "graded", "mean_ratio", "median_ratio", "iqm_ratio",
            "iqm_ci", "score", "worst")
#: the CSV's columns: the label, then the row flattened (``iqm_ci`` and ``worst`` in two columns each)
CSV_COLUMNS = ("scenarios", "failed", "feasible", "feasible_fraction", "graded", "mean_ratio", "median_ratio",
               "iqm_ratio", "iqm_ci_low", "iqm_ci_high", "worst_ratio", "worst_scenario", "score")
#: what the table's columns mean, for the text above it
TABLE_NOTE = ("Ratios to BCD are over the feasible plans on scenarios BCD solved (a grade is only given to a feasible "
              "plan); IQM is their interquartile mean, with its 95 % percentile-bootstrap interval over those "
              "scenarios (one deterministic episode each); worst is the lowest of them, on the scenario named; score "
              "is the mean over every scenario with 0 for an infeasible plan.")


def grade_row(ratios: Mapping[str, float | None], feasible: Mapping[str, bool],
              failed: Iterable[str] = ()) -> dict[str, Any]:
    """The row of one policy from each scenario's ratio to BCD (None: no ratio) and feasibility (same keys).

    ``failed`` names the scenarios the policy could not plan (each must be in ``ratios``, as infeasible). The
    one summarizing function of the table: see the module docstring for the keys.
    """
    if set(ratios) != set(feasible):
        raise ValueError(f"grade_row: ratios and feasible must name the same scenarios; got {sorted(ratios)} and "
                         f"{sorted(feasible)}")
    failed = set(failed)
    if not failed <= set(ratios) or any(feasible[k] for k in failed):
        raise ValueError(f"grade_row: a failed scenario must be one of the scenarios, infeasible; got {sorted(failed)}")
    grade = SuiteGrade(dict(ratios), {k: bool(v) for k, v in feasible.items()})
    graded = [float(v) for v in grade.graded.values()]
    n = len(grade.ratios)
    ci = None
    if len(graded) >= 2:
        s = summarize(graded)
        ci = [s.iqm_ci_low, s.iqm_ci_high]
    worst = grade.worst
    return {"scenarios": n, "failed": len(failed), "feasible": grade.n_feasible,
            "feasible_fraction": grade.n_feasible / max(n, 1), "graded": len(graded),
            "mean_ratio": grade.mean_graded, "median_ratio": float(np.median(graded)) if graded else None,
            "iqm_ratio": float(iqm(np.asarray(graded))) if graded else None, "iqm_ci": ci, "score": grade.score,
            "worst": None if worst is None else {"scenario": worst[0], "ratio": worst[1]}}


def row_of_grade(grade: SuiteGrade) -> dict[str, Any]:
    """The row of a :class:`~agents.evaluation.SuiteGrade` (``grade_on_suite``'s result, a run's summary)."""
    return grade_row(grade.ratios, grade.feasible)


def rows_of_metrics(metrics: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """A row per policy of a report's ``metrics`` (:func:`agents.report.write_report`, metrics.json), in the order the
    policies first appear; each over the scenarios it was played on."""
    names = list(dict.fromkeys(name for data in metrics.values() for name in data["policies"]))
    rows = {}
    for name in names:
        played = {tag: data["policies"][name] for tag, data in metrics.items() if name in data["policies"]}
        rows[name] = grade_row({tag: m["ratio_to_bcd"] for tag, m in played.items()},
                               {tag: bool(m["feasible"]) for tag, m in played.items()},
                               [tag for tag, m in played.items() if m["status"] != "ok"])
    return rows


def gamma_bin(gamma_db: float) -> str:
    """The 10 dB bin of Gamma a scenario falls in, as ``"[-110, -100) dB"`` (the wide range, -120 to -90 dB, is three
    of them)."""
    low = 10.0 * np.floor(gamma_db / 10.0 + 1e-9)  # (the 1e-9: -110 dB read back from watts stays in its own bin)
    return f"[{low:.0f}, {low + 10:.0f}) dB"


#: The report's slicings: name -> (column label, a scenario's slice, the slices' sort key).
SLICINGS = {
    "k": ("K", lambda s: str(s.n_gds), int),
    "gamma": ("Gamma", lambda s: gamma_bin(10.0 * float(np.log10(s.gamma_w))),
              lambda label: float(label.split(",")[0].strip("[("))),
}


def slice_rows(metrics: Mapping[str, Any], scenarios: Mapping[str, Any], slicing: str) -> dict[str, dict[str, Any]]:
    """``{slice: {policy: row}}`` of a report's ``metrics`` over ``scenarios`` (tag -> Scenario) by ``slicing`` (a key
    of :data:`SLICINGS`), the slices in their order; each row is :func:`rows_of_metrics`' over the slice's
    scenarios."""
    return {label: rows_of_metrics(part) for label, part in slice_groups(metrics, scenarios, slicing).items()}


def slice_groups(metrics: Mapping[str, Any], scenarios: Mapping[str, Any], slicing: str) -> dict[str, dict[str, Any]]:
    """``{slice: {tag: metrics[tag]}}``: a report's ``metrics`` split by ``slicing`` (a key of :data:`SLICINGS`), the
    slices in their order."""
    _, label_of, key = SLICINGS[slicing]
    groups: dict[str, dict[str, Any]] = {}
    for tag, data in metrics.items():
        groups.setdefault(label_of(scenarios[tag]), {})[tag] = data
    return {label: groups[label] for label in sorted(groups, key=key)}


def sliced_table(sliced: Mapping[str, Mapping[str, Mapping[str, Any]]], column: str, digits: int = 1) -> str:
    """:func:`slice_rows`' result as one Markdown table: a line per slice and policy (``column`` names the slice)."""
    rows = {f"{label} · {name}": row for label, by_policy in sliced.items() for name, row in by_policy.items()}
    return markdown_table(rows, label=f"{column} · policy", order=list(rows), digits=digits)


def ranked(rows: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Row names in model selection's order: more feasible plans first, then the higher score (stable otherwise)."""
    return sorted(rows, key=lambda n: (-rows[n]["feasible"], -rows[n]["score"]))


def pct(v: float | None, digits: int = 1) -> str:
    """A ratio as a percentage without the sign (``95.3``), or ``n/a``."""
    return "n/a" if v is None else f"{100 * v:.{digits}f}"


def _cells(row: Mapping[str, Any], digits: int) -> list[str]:
    p = lambda v: pct(v, digits)  # noqa: E731
    ci = row.get("iqm_ci")
    ci = "" if ci is None else f" [{p(ci[0])}, {p(ci[1])}]"
    worst = row.get("worst")
    worst = "n/a" if worst is None else f"{p(worst['ratio'])} ({worst['scenario']})"
    return [f"{row['feasible']}/{row['scenarios']} ({pct(row['feasible_fraction'], 0)} %)", str(row.get("failed", 0)),
            p(row["mean_ratio"]), p(row.get("median_ratio")), p(row["iqm_ratio"]) + ci, worst, p(row["score"])]


def markdown_table(rows: Mapping[str, Mapping[str, Any]], *, label: str = "policy", order: Sequence[str] | None = None,
                   extra: Mapping[str, Mapping[str, str]] | None = None, digits: int = 1,
                   over: str = "scenario") -> str:
    """The Markdown table of ``rows`` (name -> row): one line per row, in :func:`ranked` order unless ``order``.

    Columns: ``label``, feasible n/N (%), failed, mean, median, IQM [95 % CI] and worst % of BCD (with the
    ``over`` it is on: a scenario, or a seed where the rows' "scenarios" are seeds), score (%); then one column per
    key of ``extra`` (header -> row name -> cell text, "" where a row has none). Percentages with ``digits``
    decimals.
    """
    extra = dict(extra or {})
    names = list(order) if order is not None else ranked(rows)
    head = [label, "feasible", "failed", "mean % of BCD", "median", "IQM [95 % CI]", f"worst % of BCD ({over})",
            "score (%)", *extra]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in names:
        cells = [str(name), *_cells(rows[name], digits), *(str(col.get(name, "")) for col in extra.values())]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def csv_table(rows: Mapping[str, Mapping[str, Any]], *, label: str = "policy",
              order: Sequence[str] | None = None) -> str:
    """The rows as CSV (``label`` then :data:`CSV_COLUMNS`), in :func:`ranked` order unless ``order``."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=(label, *CSV_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for name in (list(order) if order is not None else ranked(rows)):
        m = rows[name]
        ci, worst = m.get("iqm_ci") or [None, None], m.get("worst") or {}
        flat = {**{k: m.get(k) for k in CSV_COLUMNS}, "iqm_ci_low": ci[0], "iqm_ci_high": ci[1],
                "worst_ratio": worst.get("ratio"), "worst_scenario": worst.get("scenario")}
        writer.writerow({label: name, **{k: "" if v is None else v for k, v in flat.items()}})
    return buf.getvalue()


def row_line(name: str, row: Mapping[str, Any], over: str | None = None) -> str:
    """One row in one line: ``NAME on OVER: feasible n/N[, failed f], mean % of BCD, IQM [CI], worst (scenario)``."""
    where = f" on {over}" if over else ""
    text = f"{name}{where}: feasible {row['feasible']}/{row['scenarios']}"
    if row.get("failed"):
        text += f", failed {row['failed']}"
    if row["mean_ratio"] is None:
        return text + ", no feasible plan to grade"
    ci = row.get("iqm_ci")
    ci = "" if ci is None else f" [{pct(ci[0])}, {pct(ci[1])}]"
    worst = row.get("worst")
    worst = "" if worst is None else f", worst {pct(worst['ratio'])} % ({worst['scenario']})"
    return f"{text}, mean {pct(row['mean_ratio'])} % of BCD, IQM {pct(row['iqm_ratio'])} %{ci}{worst}"


def over_seeds(scores: Sequence[Mapping[str, float]]) -> SeedSummary:
    """The statistics over seeds of per-scenario scores (one mapping per seed, scenario -> score, 0 for an infeasible
    plan, every seed on the same scenarios; at least 2 seeds): :func:`agents.stats.summarize_tasks`."""
    if len(scores) < 2:
        raise ValueError(f"over_seeds: need at least 2 seeds, got {len(scores)}")
    ids = sorted(scores[0])  # the scenarios in one order whatever each mapping's (the resamples depend on it)
    if any(set(s) != set(ids) for s in scores):
        raise ValueError("over_seeds: every seed must be graded on the same scenarios")
    return summarize_tasks([[float(s[k]) for k in ids] for s in scores])


def over_seeds_line(what: str, summary: SeedSummary, n_scenarios: int, digits: int = 1) -> str:
    """:func:`over_seeds`'s summary in one line, for ``what`` (``"best/ over 5 seeds on test"``)."""
    p = lambda v: pct(v, digits)  # noqa: E731
    return (f"{what}: score mean {p(summary.mean)} % (min {p(summary.min)}, max {p(summary.max)}); IQM of the "
            f"{summary.n * n_scenarios} (seed, scenario) scores {p(summary.iqm)} % (stratified bootstrap 95 % CI "
            f"{p(summary.iqm_ci_low)}-{p(summary.iqm_ci_high)} %)")
