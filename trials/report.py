"""Success rates from the ledger: the paper's real-robot table, intervals and paired tests.

Rates count finished trials (status ``done`` or ``failed``: ``trials.ledger.FINISHED``) whose
outcome is labelled; aborted trials are listed but never counted as failures or successes. Intervals are Wilson score
intervals (95 %); two methods run on the same scenes are compared with the exact McNemar
test (a two-sided binomial test on the discordant pairs).
"""

from __future__ import annotations

import csv
import io
import json
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterable, Sequence

from trials.ledger import FINISHED

CONFIDENCE = 0.95  # of the intervals
ALPHA = 0.05

# --by choice -> ledger column
GROUP_COLUMNS = {"method": "method", "kind": "instruction_kind", "rig": "rig", "scene": "scene_id",
                 "session": "session_id"}
OUTCOMES = {"grounding": "grounding_correct", "grasp": "grasp_success"}


def wilson_interval(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (scipy's); (0, 1) when there are no trials."""
    if n == 0:
        return 0.0, 1.0
    from scipy.stats import binomtest  # scipy is slow to import: only when a rate is asked for

    ci = binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return max(0.0, float(ci.low)), min(1.0, float(ci.high))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p: a two-sided binomial test of b successes in b + c discordant pairs at 1/2."""
    if b + c == 0:
        return 1.0
    from scipy.stats import binomtest

    return min(1.0, float(binomtest(b, b + c, 0.5).pvalue))


@dataclass(frozen=True)
class Rate:
    successes: int
    n: int

    @property
    def value(self) -> float | None:
        return self.successes / self.n if self.n else None

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.n)

    def to_dict(self) -> dict:
        low, high = self.interval
        return {"successes": self.successes, "n": self.n, "rate": self.value, "low": low, "high": high}


@dataclass(frozen=True)
class GroupStats:
    group: str
    trials: int  # finished trials
    aborted: int
    running: int
    grounding: Rate
    grasp: Rate

    def to_dict(self) -> dict:
        return {
            "group": self.group, "trials": self.trials, "aborted": self.aborted, "running": self.running,
            "grounding": self.grounding.to_dict(), "grasp": self.grasp.to_dict(),
        }


def _group_value(row: dict, column: str) -> str:
    value = row.get(column)
    return "(none)" if value in (None, "") else str(value)


def group_rates(rows: Iterable[dict], by: str = "method") -> list[GroupStats]:
    """One ``GroupStats`` per value of the ``by`` column, in first-seen order."""
    if by not in GROUP_COLUMNS:
        raise ValueError(f"--by must be one of {', '.join(GROUP_COLUMNS)}, not {by!r}")
    column = GROUP_COLUMNS[by]
    groups: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        groups[_group_value(row, column)].append(row)
    out = []
    for name, members in groups.items():
        done = [r for r in members if r.get("status") in FINISHED]

        def rate(outcome: str) -> Rate:
            labelled = [r[outcome] for r in done if r.get(outcome) is not None]
            return Rate(sum(bool(v) for v in labelled), len(labelled))

        out.append(GroupStats(
            group=name, trials=len(done),
            aborted=sum(r.get("status") == "aborted" for r in members),
            running=sum(r.get("status") == "running" for r in members),
            grounding=rate("grounding_correct"), grasp=rate("grasp_success"),
        ))
    return out


# -- paired comparison ---------------------------------------------------------------------


@dataclass(frozen=True)
class PairedComparison:
    method_a: str
    method_b: str
    outcome: str  # "grounding" or "grasp"
    pairs: int
    both: int
    a_only: int  # discordant: A succeeded, B failed
    b_only: int
    neither: int
    p_value: float
    alpha: float = ALPHA

    @property
    def significant(self) -> bool:
        return self.pairs > 0 and self.p_value < self.alpha

    @property
    def a_successes(self) -> int:
        return self.both + self.a_only

    @property
    def b_successes(self) -> int:
        return self.both + self.b_only

    def sentence(self) -> str:
        what = "grounding" if self.outcome == "grounding" else "grasp success"
        a, b = self.method_a, self.method_b
        if self.pairs == 0:
            return (f"{what}: no trials of {a} and {b} share a scene and instruction, so they cannot be "
                    f"compared pairwise; run both methods on the same scenes (same scene_id and instruction).")
        pct = lambda k: 100.0 * k / self.pairs  # noqa: E731
        verdict = (
            f"the difference is significant at the {self.alpha:g} level"
            if self.significant else f"the difference is not significant at the {self.alpha:g} level"
        )
        better = ""
        if self.significant:
            better = f" ({a if self.a_only > self.b_only else b} is better)"
        return (
            f"{what}, {a} vs {b} on {self.pairs} paired trials (same scene and instruction): "
            f"{a} {self.a_successes}/{self.pairs} ({pct(self.a_successes):.1f}%), "
            f"{b} {self.b_successes}/{self.pairs} ({pct(self.b_successes):.1f}%); "
            f"discordant pairs {self.a_only} ({a} only) vs {self.b_only} ({b} only); "
            f"exact McNemar p = {self.p_value:.4f}: {verdict}{better}."
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(significant=self.significant, sentence=self.sentence())
        return d


def pair_trials(rows: Iterable[dict], method_a: str, method_b: str, outcome: str) -> list[tuple[bool, bool]]:
    """(A outcome, B outcome) for trials of both methods on the same scene and instruction.

    Within one (scene_id, instruction), the i-th labelled finished trial of A is paired with
    the i-th of B in start order; trials without a partner are left out.
    """
    column = OUTCOMES[outcome]
    by_key: dict[tuple, dict[str, list[dict]]] = defaultdict(lambda: {method_a: [], method_b: []})
    for row in rows:
        if row.get("status") not in FINISHED or row.get(column) is None or row.get("scene_id") in (None, ""):
            continue
        if row.get("method") in (method_a, method_b):
            by_key[(row["scene_id"], row.get("instruction") or "")][row["method"]].append(row)
    pairs: list[tuple[bool, bool]] = []
    for members in by_key.values():
        a_rows = sorted(members[method_a], key=lambda r: (r.get("started_at") or "", r["id"]))
        b_rows = sorted(members[method_b], key=lambda r: (r.get("started_at") or "", r["id"]))
        pairs.extend((bool(a[column]), bool(b[column])) for a, b in zip(a_rows, b_rows))
    return pairs


def compare_methods(rows: Iterable[dict], method_a: str, method_b: str, outcome: str = "grasp", alpha: float = ALPHA) -> PairedComparison:
    if outcome not in OUTCOMES:
        raise ValueError(f"outcome must be one of {list(OUTCOMES)}, not {outcome!r}")
    pairs = pair_trials(list(rows), method_a, method_b, outcome)
    both = sum(a and b for a, b in pairs)
    a_only = sum(a and not b for a, b in pairs)
    b_only = sum(b and not a for a, b in pairs)
    neither = len(pairs) - both - a_only - b_only
    return PairedComparison(method_a, method_b, outcome, len(pairs), both, a_only, b_only, neither,
                            mcnemar_exact(a_only, b_only), alpha)


# -- output ---------------------------------------------------------------------------------


def _cell(rate: Rate) -> str:
    value = rate.value
    if value is None:
        return "-"
    low, high = rate.interval
    return f"{100 * value:5.1f}  ({rate.successes}/{rate.n})  [{100 * low:.1f}, {100 * high:.1f}]"


def format_table(groups: list[GroupStats], by: str = "method") -> str:
    """The paper's real-robot table: method | grounding % | grasp success %, with counts and intervals."""
    header = [by, "n", "grounding %", "grasp success %"]
    body = [[g.group, str(g.trials), _cell(g.grounding), _cell(g.grasp)] for g in groups]
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(4)]

    def line(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) if i == 1 else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    lines = [line(r) for r in body]
    rule = "-" * max(len(x) for x in [line(header), *lines])
    out = [line(header), rule, *lines, rule]
    aborted = sum(g.aborted for g in groups)
    running = sum(g.running for g in groups)
    note = "% (successes/labelled finished trials) [Wilson 95% interval]"
    if aborted or running:
        note += f"; not counted: {aborted} aborted, {running} running"
    out.append(note)
    return "\n".join(out)


def to_csv(groups: list[GroupStats], by: str = "method") -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([by, "trials", "aborted", "running",
                     "grounding_successes", "grounding_n", "grounding_pct", "grounding_low_pct", "grounding_high_pct",
                     "grasp_successes", "grasp_n", "grasp_pct", "grasp_low_pct", "grasp_high_pct"])
    for g in groups:
        cells: list = [g.group, g.trials, g.aborted, g.running]
        for rate in (g.grounding, g.grasp):
            low, high = rate.interval
            pct = "" if rate.value is None else f"{100 * rate.value:.2f}"
            cells += [rate.successes, rate.n, pct, f"{100 * low:.2f}", f"{100 * high:.2f}"]
        writer.writerow(cells)
    return buffer.getvalue()


def to_json(groups: list[GroupStats], by: str = "method", comparisons: Sequence[PairedComparison] = ()) -> str:
    return json.dumps(
        {"by": by, "groups": [g.to_dict() for g in groups], "comparisons": [c.to_dict() for c in comparisons]},
        indent=2,
    )


BAR_COLOURS = {"grounding": "#4C72B0", "grasp": "#DD8452"}


def figure(panels: Sequence[tuple[str, list[GroupStats]]]):
    """A matplotlib Figure with one panel per (grouping, groups): grounding and grasp bars per group, with
    Wilson 95% whiskers and k/n under each bar. Several panels side by side (e.g. by method, by session)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    widths = [max(3.0, 1.6 * len(groups) + 1.0) for _, groups in panels]
    fig = Figure(figsize=(sum(widths) + 0.5, 3.6), dpi=120)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), squeeze=False, width_ratios=widths)[0]
    width = 0.38
    for ax, (by, groups) in zip(axes, panels):
        x = np.arange(len(groups))
        for offset, (label, attr) in zip((-width / 2, width / 2), (("grounding", "grounding"), ("grasp success", "grasp"))):
            rates = [getattr(g, attr) for g in groups]
            values = np.array([100 * (r.value or 0.0) for r in rates])
            lows = np.array([100 * r.interval[0] for r in rates])
            highs = np.array([100 * r.interval[1] for r in rates])
            err = np.vstack([np.clip(values - lows, 0, None), np.clip(highs - values, 0, None)])
            bars = ax.bar(x + offset, values, width, yerr=err, capsize=4, label=label, color=BAR_COLOURS[attr],
                          gid=attr)
            for bar, rate in zip(bars, rates):
                ax.annotate(f"{rate.successes}/{rate.n}", (bar.get_x() + bar.get_width() / 2, 1), ha="center",
                            va="bottom", fontsize=7, color="white")
        ax.set_xticks(x, [g.group for g in groups], fontsize=7 if by == "session" else None)
        ax.set_ylim(0, 118)  # room for the legend above the 100 % whiskers
        ax.set_ylabel("%")
        ax.set_title(f"success rates by {by} (Wilson 95% intervals)", fontsize=9)
        ax.legend(fontsize=8, loc="upper center", ncol=2, frameon=False)
    fig.tight_layout()
    return fig


def plot(groups: list[GroupStats], path: str | Path, by: str = "method",
         sessions: list[GroupStats] | None = None) -> Path:
    """Bars of grounding and grasp success per group with Wilson 95% whiskers, as a PNG; with ``sessions`` (the
    same trials grouped by session) a second panel per session."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    panels = [(by, groups)] + ([("session", sessions)] if sessions else [])
    figure(panels).savefig(path)
    return path
