"""The published R=5 numbers of Cheney, Bongard, SunSpiral & Lipson 2018 (J. R. Soc.
Interface 15: 20170937), and a table that sets a reproduction's beside them.

The paper's Table 1 is at generation 5000 over 30 trials a treatment; its text also gives
the mean best distances at generation 1000 (morph 25.93, none 20.99). ``None`` marks a
number the paper does not give. A treatment of a reproduction is matched to the paper's by
its protection, at R=5, with morph protection only without a threshold (the paper's
Table 1 is threshold 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

PROTECTIONS = ("none", "morph", "control")  # the paper's column order

# The mean best distances (voxel lengths) the paper gives, per protection: (generation, value).
BEST_DISTANCE_R5 = {"morph": ((1000, 25.93), (5000, 31.95)),
                    "none": ((1000, 20.99), (5000, 21.72)),
                    "control": ((5000, 22.05),)}

# Table 1 at generation 5000: measure (results_rows' key) -> value per protection.
TABLE1_R5 = {
    "best_fitness": {"none": 21.72, "morph": 31.95, "control": 22.05},
    "overtakes": {"none": 1.4, "morph": 76.7, "control": 1.3},
    "best_so_far_morphologies": {"none": 10.1, "morph": 24.2, "control": None},
    "controller_overtakes": {"none": None, "morph": None, "control": 74.5},
}
MEASURES = {"best_fitness": "mean best distance", "overtakes": "morphological overtakes",
            "best_so_far_morphologies": "best-so-far morphologies",
            "controller_overtakes": "controller overtakes"}

# The rank-sum p-values of best distance at generation 5000.
P_R5 = {("morph", "none"): 6e-6, ("morph", "control"): 1e-4, ("none", "control"): 0.24}

Row = dict[str, Any]


def paper_protection(row: Row) -> str | None:
    """The paper's treatment a results or p-value row's treatment stands for, or None."""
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
        paper = " / ".join(_num(TABLE1_R5[key][p]) for p in cols)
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
    pairs = [f"{a} vs {b} p = {_p(found[a, b])} (the paper: {_p(P_R5[a, b])})"
             for a, b in P_R5 if (a, b) in found]
    if pairs:
        lines += ["", f"Rank-sum p at generation {gen}: " + "; ".join(pairs) + "."]
    return lines


def _num(x: float | None) -> str:
    return "—" if x is None else f"{x:g}"


def _p(p: float) -> str:
    return "n/a" if not math.isfinite(p) else f"{p:.2g}"


def _ci(r: Row, key: str) -> str:
    mean, low, high = (float(r[k]) for k in (key, f"{key}_low", f"{key}_high"))
    if not math.isfinite(mean):
        return "n/a"
    if not (math.isfinite(low) and math.isfinite(high)):
        return f"{mean:.2f}"
    return f"{mean:.2f} [{low:.2f}, {high:.2f}]"
