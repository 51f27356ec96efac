"""The paper's results tables (Cheney et al. 2018, tables 1-2) as rows, CSV and Markdown.

:func:`results_rows` gives one row per treatment at a generation g: mean best fitness with
its bootstrap CI (:func:`generation_rows`: that at several generations); the mean
lineage overtakes (morphological, and controller; the README's "Analysis") and
best-so-far turnover with CIs, counted over generations 0 to g; and the
age-zero fitness trend over the same generations. At a run's last generation these are
whole-run counts, as the paper's (76.7 / 1.4 / 1.3 morphological overtakes for
morph / none / control protection, and 74.5 controller overtakes for control, all at
generation 5000 of R=5, 30 trials). :func:`trial_rows` gives the same values per
trial. :func:`pairwise_rows` gives the Wilcoxon rank-sum p-value of the best fitness
between every two treatments at
each chosen generation, and :func:`within_rows` the p-value inside each treatment from
generation g1 to g2 (the paper's "progress stalls" test) with the trials' mean gain;
:func:`verdict_lines` says in words which treatment leads each comparison, by how much and
how surely. Rows are plain
dicts, so the CSV and Markdown writers need nothing but the standard library.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from torchsoft.analysis.paper import BEST_DISTANCE_R5, MEASURES, P_R5, PROTECTIONS, TABLE1_R5
from torchsoft.analysis.runs import Treatment
from torchsoft.analysis.statistics import mean_ci, rank_sum_method, rank_sum_p
from torchsoft.analysis.summary import TreatmentSummary

Row = dict[str, Any]


def fitness_curve(
    s: TreatmentSummary, *, ci_points: int = 300, **ci: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean best fitness at every generation, and its CI at up to ``ci_points`` evenly
    spaced generations (always the first and last).

    Returns:
        (generations [G], mean [G], ci_generations [C], low [C], high [C]).
    """
    mean = s.best.mean(axis=0)
    n = len(s.generations)
    at = np.unique(np.linspace(0, n - 1, min(n, max(2, ci_points))).round().astype(int))
    band = mean_ci(s.best[:, at], **ci)
    return s.generations, mean, s.generations[at], band.low, band.high


def results_rows(
    summaries: Mapping[Treatment, TreatmentSummary], generation: int = -1, **ci: Any
) -> list[Row]:
    """One row per treatment, at ``generation`` (negative counts from the end)."""
    rows = []
    for t, s in summaries.items():
        g = s.resolve(generation)
        best = _maybe_ci(s, generation, **ci)
        over, ctrl, turn = (_count_ci(s, name, generation, **ci)
                            for name in ("morph_overtakes", "controller_overtakes", "turnover"))
        trend = s.age_zero_trend(generation)
        rows.append({
            "treatment": t.label,
            "protection": t.protection,
            "threshold": "" if t.threshold is None else t.threshold,
            "resolution": t.resolution,
            "trials": len(s.seeds),
            "generation": g,
            "best_fitness": best[0], "best_fitness_low": best[1], "best_fitness_high": best[2],
            "overtakes": over[0], "overtakes_low": over[1], "overtakes_high": over[2],
            "controller_overtakes": ctrl[0], "controller_overtakes_low": ctrl[1],
            "controller_overtakes_high": ctrl[2],
            "best_so_far_morphologies": turn[0], "best_so_far_morphologies_low": turn[1],
            "best_so_far_morphologies_high": turn[2],
            "age0_slope": trend.slope, "age0_p": trend.p, "age0_n": trend.n,
        })
    return rows


def generation_rows(
    summaries: Mapping[Treatment, TreatmentSummary], generations: Sequence[int], **ci: Any
) -> list[Row]:
    """One row per treatment and each of ``generations``: the mean best fitness over
    trials with its bootstrap CI (the fitness-over-generations table)."""
    rows = []
    for gen in generations:
        for t, s in summaries.items():
            best = _maybe_ci(s, gen, **ci)
            rows.append({"treatment": t.label, "generation": s.resolve(gen),
                         "trials": len(s.seeds), "best_fitness": best[0],
                         "best_fitness_low": best[1], "best_fitness_high": best[2]})
    return rows


def trial_rows(
    summaries: Mapping[Treatment, TreatmentSummary], generation: int = -1
) -> list[Row]:
    """One row per trial at ``generation``: its best fitness and its counts over
    generations 0 to ``generation``. The per-trial values behind :func:`results_rows`, so
    batches analysed apart can be pooled later (means, CIs and rank-sum tests) without
    their histories. A treatment that did not record ``generation`` gives no rows."""
    rows = []
    for t, s in summaries.items():
        try:
            best = s.best_at(generation)
        except ValueError:
            continue
        counts = {name: s.count_at(name, generation) for name in
                  ("morph_overtakes", "controller_overtakes", "turnover")}
        for i, seed in enumerate(s.seeds.tolist()):
            rows.append({
                "treatment": t.label,
                "seed": int(seed),
                "generation": s.resolve(generation),
                "best_fitness": float(best[i]),
                "overtakes": int(counts["morph_overtakes"][i]),
                "controller_overtakes": int(counts["controller_overtakes"][i]),
                "best_so_far_morphologies": int(counts["turnover"][i]),
            })
    return rows


def pairwise_rows(
    summaries: Mapping[Treatment, TreatmentSummary], generations: Sequence[int]
) -> list[Row]:
    """Rank-sum p-values of best fitness between every two treatments, per generation."""
    rows = []
    for gen in generations:
        for a, b in itertools.combinations(summaries.values(), 2):
            xa, xb = _best_or_none(a, gen), _best_or_none(b, gen)
            rows.append({
                "test": "between",
                "generation": gen,
                "a": a.treatment.label, "b": b.treatment.label,
                "a_generation": a.resolve(gen), "b_generation": b.resolve(gen),
                "a_mean": _mean(xa), "b_mean": _mean(xb),
                "p": rank_sum_p(xa, xb) if xa is not None and xb is not None else math.nan,
                "a_trials": _finite(xa), "b_trials": _finite(xb),
            })
    return rows


FEW_TRIALS = 5  # below this many trials a side, a verdict says it cannot tell


def verdict_lines(pvalues: Sequence[Row], alpha: float = 0.05) -> list[str]:
    """One sentence per pair of treatments at the last generation compared: which leads,
    by how much, and whether the rank-sum test separates them at ``alpha``."""
    between = [r for r in pvalues if r["test"] == "between"]
    if not between:
        return []
    last = between[-1]["generation"]
    lines = []
    for r in (r for r in between if r["generation"] == last):
        a, b, ma, mb, na, nb = (r["a"], r["b"], r["a_mean"], r["b_mean"], r["a_trials"],
                                r["b_trials"])
        if not (math.isfinite(ma) and math.isfinite(mb)):
            lines.append(f"{a} vs {b}: no comparison (no finite best fitness)")
            continue
        if mb > ma:
            a, b, ma, mb, na, nb = b, a, mb, ma, nb, na
        gen = _gen(r)
        lead = (f"generation {gen}: {a} leads {b} by {ma - mb:.2f} ({ma:.2f} vs {mb:.2f}; "
                f"{na} vs {nb} trials)")
        p = r["p"]
        if not math.isfinite(p):
            lines.append(f"{lead}; no rank-sum test (a treatment has fewer than 2 trials)")
            continue
        how = f"rank-sum p = {p:.2g}, {rank_sum_method(na, nb)}"
        sure = ("significant" if p < alpha else "not significant") + f" at {alpha:g}"
        few = (f"; too few trials to tell: run at least {FEW_TRIALS} per treatment"
               if min(na, nb) < FEW_TRIALS else "")
        lines.append(f"{lead}: {how}: {sure}{few}")
    return lines


def within_rows(
    summaries: Mapping[Treatment, TreatmentSummary], g1: int, g2: int, **ci: Any
) -> list[Row]:
    """Inside each treatment, generation g1 against g2: the rank-sum p-value of best
    fitness (the paper's "progress stalls" test), and each trial's own gain in best
    fitness from g1 to g2, its mean with a bootstrap CI (``ci``: :func:`mean_ci`'s
    options). A trial's best-so-far never falls, so a gain whose CI reaches 0 is a stall;
    a trial that diverged (non-finite at either generation) is left out of the gain."""
    rows = []
    for s in summaries.values():
        x1, x2 = _best_or_none(s, g1), _best_or_none(s, g2)
        gain = (math.nan, math.nan, math.nan)
        if x1 is not None and x2 is not None:
            both = np.isfinite(x1) & np.isfinite(x2)
            if both.any():
                res = mean_ci(x2[both] - x1[both], **ci)
                gain = (float(res.mean), float(res.low), float(res.high))
        rows.append({
            "test": "within",
            "generation": "",
            "a": s.treatment.label, "b": s.treatment.label,
            "a_generation": s.resolve(g1), "b_generation": s.resolve(g2),
            "a_mean": _mean(x1), "b_mean": _mean(x2),
            "p": rank_sum_p(x1, x2) if x1 is not None and x2 is not None else math.nan,
            "gain": gain[0], "gain_low": gain[1], "gain_high": gain[2],
        })
    return rows


def write_csv(rows: Iterable[Row], path: str | Path) -> Path:
    """Write dict rows as CSV: the columns are every row's keys, in order of first
    appearance; a row without a column leaves it empty."""
    rows = list(rows)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        if rows:
            writer = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
            writer.writeheader()
            writer.writerows(rows)
    return path


def paper_protection(row: Row) -> str | None:
    """The paper's treatment (paper.PROTECTIONS) a results row stands for, or None: matched
    by its protection, at R=5, and morph protection only without a threshold (the paper's
    Table 1 is threshold 0)."""
    if int(row["resolution"]) != 5 or row["protection"] not in PROTECTIONS:
        return None
    if row["protection"] == "morph" and row["threshold"] not in ("", None, 0, 0.0):
        return None
    return row["protection"]


def table1_markdown(results: Sequence[Row], pvalues: Sequence[Row]) -> list[str]:
    """Markdown lines: this analysis's Table 1 measures (results_rows, each with its CI)
    beside the paper's, and the rank-sum p-values at the same generation beside the
    paper's; empty when no treatment matches one of the paper's."""
    ours = {p: r for r in results if (p := paper_protection(r))}
    if not ours:
        return []
    cols = [p for p in PROTECTIONS if p in ours]
    (gen,) = {ours[p]["generation"] for p in cols}
    trials = "/".join(str(ours[p]["trials"]) for p in cols)
    lines = [f"Generation {gen}, {trials} trials ({' / '.join(cols)}); the paper: generation "
             "5000, 30 trials a treatment.", "",
             "| measure | " + " | ".join(ours[p]["treatment"] for p in cols)
             + " | the paper at 5000 (" + " / ".join(cols) + ") |",
             "| --- |" + " --- |" * len(cols) + " --- |"]
    for key, name in MEASURES.items():
        paper = " / ".join("—" if (v := TABLE1_R5[key][p]) is None else f"{v:g}" for p in cols)
        lines.append(f"| {name} | " + " | ".join(_ci(ours[p], key) for p in cols)
                     + f" | {paper} |")
    at_gen = {p: v for p in cols for g, v in BEST_DISTANCE_R5[p] if g == gen and g != 5000}
    if at_gen:
        lines += ["", f"The paper's mean best distance at generation {gen}: "
                  + ", ".join(f"{p} {v:g}" for p, v in at_gen.items()) + "."]
    label = {ours[p]["treatment"]: p for p in cols}
    found = {}
    for r in pvalues:
        a, b = label.get(r["a"]), label.get(r["b"])
        if r["test"] == "between" and a and b and r["a_generation"] == gen:
            found[(a, b) if (a, b) in P_R5 else (b, a)] = float(r["p"])
    pairs = [f"{a} vs {b} p = {f'{found[a, b]:.2g}' if math.isfinite(found[a, b]) else 'n/a'}"
             f" (the paper: {P_R5[a, b]:.2g})" for a, b in P_R5 if (a, b) in found]
    if pairs:
        lines += ["", f"Rank-sum p at generation {gen}: " + "; ".join(pairs) + "."]
    return lines


def results_markdown(results: Sequence[Row], pvalues: Sequence[Row],
                     by_generation: Sequence[Row] = (), *, paper: bool = False) -> str:
    """The tables as Markdown, laid out like the paper's results tables, and (given
    :func:`generation_rows`) the mean best fitness at each chosen generation; with
    ``paper``, the Table 1 measures beside the paper's (:func:`table1_markdown`)."""
    lines = ["# Results", ""]
    verdicts = verdict_lines(pvalues)
    if verdicts:
        lines += ["## Verdict", "", *(f"- {v}" for v in verdicts), ""]
    if results:
        gens = sorted({r["generation"] for r in results})
        lines += [
            f"Means over trials at generation {', '.join(map(str, gens))}, "
            "95% bootstrap CI in brackets. Overtakes (lineage-based, after Cheney et al. "
            "2018; defined in torchsoft's README, \"Analysis\"), best-so-far morphologies "
            "and the age-0 trend count generations 0 to that one.",
            "",
            "| treatment | trials | mean best fitness | morphological overtakes "
            "| controller overtakes "
            "| best-so-far morphologies | age-0 fitness slope (p) |",
            "| --- | ---: | --- | --- | --- | --- | --- |",
        ]
        single = [r["treatment"] for r in results if r["trials"] < 2]
        if single:
            lines[-3:-3] = ["", f"One trial gives no statistics: {', '.join(single)} "
                                f"{'has' if len(single) == 1 else 'have'} a single trial, so "
                                "no CI and no rank-sum p-value."]
        for r in results:
            lines.append(
                f"| {r['treatment']} | {r['trials']} "
                f"| {_ci(r, 'best_fitness')} | {_ci(r, 'overtakes')} "
                f"| {_ci(r, 'controller_overtakes')} "
                f"| {_ci(r, 'best_so_far_morphologies')} "
                f"| {_num(r['age0_slope'], 3, sci=True)} ({_p(r['age0_p'])}, n={r['age0_n']}) |"
            )
    beside = table1_markdown(results, pvalues) if paper else []
    if beside:
        lines += ["", "## Beside the paper's Table 1 (R=5)", "", *beside]
    gens = sorted({r["generation"] for r in by_generation})
    if len(gens) > 1:
        labels = list(dict.fromkeys(r["treatment"] for r in by_generation))
        cell = {(r["treatment"], r["generation"]): r for r in by_generation}
        lines += ["", "## Mean best fitness by generation (95% bootstrap CI)", "",
                  "| generation | " + " | ".join(labels) + " |",
                  "| ---: |" + " --- |" * len(labels)]
        for g in gens:
            lines.append(f"| {g} | " + " | ".join(
                _ci(cell[t, g], "best_fitness") if (t, g) in cell else "n/a"
                for t in labels) + " |")
    between = [r for r in pvalues if r["test"] == "between"]
    if between:
        lines += ["", "## Between treatments (Wilcoxon rank-sum on best fitness; exact p at "
                  "8 trials a side or fewer)", "",
                  "| generation | A | B | mean A | mean B | p |",
                  "| ---: | --- | --- | ---: | ---: | ---: |"]
        for r in between:
            lines.append(f"| {_gen(r)} | {r['a']} | {r['b']} | {_num(r['a_mean'])} "
                         f"| {_num(r['b_mean'])} | {_p(r['p'])} |")
    within = [r for r in pvalues if r["test"] == "within"]
    if within:
        lines += ["", "## Within a treatment, generation g1 vs g2 (rank-sum; the gain is "
                  "each trial's own, mean and 95% bootstrap CI)", "",
                  "| treatment | g1 | g2 | mean at g1 | mean at g2 | gain | p |",
                  "| --- | ---: | ---: | ---: | ---: | --- | ---: |"]
        for r in within:
            lines.append(f"| {r['a']} | {r['a_generation']} | {r['b_generation']} "
                         f"| {_num(r['a_mean'])} | {_num(r['b_mean'])} | {_ci(r, 'gain')} "
                         f"| {_p(r['p'])} |")
    return "\n".join(lines) + "\n"


def _count_ci(
    s: TreatmentSummary, measure: str, generation: int, **ci: Any
) -> tuple[float, float, float]:
    try:
        x = s.count_at(measure, generation).astype(float)
    except ValueError:  # the generation was not recorded
        return math.nan, math.nan, math.nan
    res = mean_ci(x, **ci)
    return float(res.mean), float(res.low), float(res.high)


def _maybe_ci(s: TreatmentSummary, generation: int, **ci: Any) -> tuple[float, float, float]:
    x = _best_or_none(s, generation)
    if x is None:
        return math.nan, math.nan, math.nan
    res = mean_ci(x, **ci)
    return float(res.mean), float(res.low), float(res.high)


def _best_or_none(s: TreatmentSummary, generation: int) -> np.ndarray | None:
    try:
        return s.best_at(generation)
    except ValueError:
        return None


def _finite(x: np.ndarray | None) -> int:
    return 0 if x is None else int(np.isfinite(x).sum())


def _mean(x: np.ndarray | None) -> float:
    if x is None:
        return math.nan
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else math.nan


def _gen(r: Row) -> str:
    a, b = r["a_generation"], r["b_generation"]
    return str(a) if a == b else f"{a} / {b}"


def _num(x: Any, digits: int = 2, *, sci: bool = False) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}e}" if sci else f"{x:.{digits}f}"


def _p(p: float) -> str:
    if not math.isfinite(p):
        return "p n/a"
    if p < 1e-300:  # below float64's range: scipy reports 0, which is not a p-value
        return "p<1e-300"
    return f"p={p:.2g}"


def _ci(r: Row, key: str, digits: int = 2) -> str:
    mean, low, high = r[key], r[f"{key}_low"], r[f"{key}_high"]
    if not math.isfinite(mean):
        return "n/a"
    if not (math.isfinite(low) and math.isfinite(high)):
        return _num(mean, digits)
    return f"{_num(mean, digits)} [{_num(low, digits)}, {_num(high, digits)}]"
