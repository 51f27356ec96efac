"""REPRODUCTION.md's 1000-generation tables are what scripts/analyze.py computes from the
CSVs committed beside them (docs/reproduction/vx1-1000), so the two cannot drift apart:
the pooled Table 1 section over every committed seed, and the ten-trial section."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "reproduction" / "vx1-1000"
# the table's columns, in REPRODUCTION.md's order, as analyze.py names the treatments
COLUMNS = ("none R=5", "morph t=0 R=5", "control R=5")
CELL = re.compile(r"\*{0,2}([\d.]+)\*{0,2} \[([\d.]+), ([\d.]+)\]")


def section(title: str) -> str:
    """The REPRODUCTION.md section whose heading starts with ``title``."""
    text = (ROOT / "REPRODUCTION.md").read_text()
    (found,) = [s for s in text.split("\n## ")[1:] if s.startswith(title)]
    return found


def table_after(text: str, caption: str) -> dict[str, list[tuple[str, str, str]]]:
    """first cell -> [(mean, low, high)] of the next three cells, from the table that
    follows ``caption``."""
    table = text.split(caption)[1].split("\n\n")[1]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if CELL.fullmatch(cells[1] if len(cells) > 1 else ""):
            rows[cells[0]] = [CELL.fullmatch(c).groups() for c in cells[1:4]]
    return rows


def documented_table() -> dict[int, list[tuple[str, str, str]]]:
    """generation -> [(mean, low, high)] per column, from the ten-trial section's table."""
    ten = section("`repro_full` on the paper's simulator (VX1 default), 1000 generations")
    return {int(k): v for k, v in table_after(ten, "**Mean best fitness**").items()}


def analysed(tmp_path: Path, seeds: list[int]) -> tuple[dict, dict]:
    """analyze.py --from-csv on those seeds' CSVs: best_by_generation and results rows."""
    csvs = [str(DATA / f"seed{s}-generations.csv.gz") for s in seeds]
    subprocess.run([sys.executable, str(ROOT / "scripts" / "analyze.py"), "--from-csv", *csvs,
                    "-o", str(tmp_path), "--generations", "100,250,500,750,1000"],
                   check=True, capture_output=True, cwd=ROOT)
    by_generation = {(r["treatment"], int(r["generation"])): r
                     for r in csv.DictReader((tmp_path / "best_by_generation.csv").open())}
    results = {r["treatment"]: r for r in csv.DictReader((tmp_path / "results.csv").open())}
    return by_generation, results


def three(row: dict, key: str) -> tuple[str, str, str]:
    return tuple(f"{float(row[k]):.2f}" for k in (key, f"{key}_low", f"{key}_high"))


def test_the_pooled_table_1_is_every_committed_csv(tmp_path):
    seeds = sorted(int(p.name.split("-")[0].removeprefix("seed"))
                   for p in DATA.glob("seed*-generations.csv.gz"))
    assert seeds == list(range(1, len(seeds) + 1)) and len(seeds) > 14
    by_generation, results = analysed(tmp_path, seeds)
    pooled = section("Table 1 at the paper's scale")
    assert pooled.startswith(f"Table 1 at the paper's scale: {len(seeds)} trials")
    means = table_after(pooled, "**Mean best distance**")
    assert sorted(int(g) for g in means) == [100, 250, 500, 750, 1000]
    for g, cells in means.items():
        for name, cell in zip(COLUMNS, cells, strict=True):
            assert int(by_generation[(name, int(g))]["trials"]) == len(seeds)
            assert three(by_generation[(name, int(g))], "best_fitness") == cell, (name, g)
    measures = table_after(pooled, "**Table 1, side by side**")
    keys = {"mean best distance": "best_fitness", "morphological overtakes": "overtakes",
            "best-so-far morphologies": "best_so_far_morphologies",
            "controller overtakes": "controller_overtakes"}
    assert sorted(measures) == sorted(keys)
    for measure, cells in measures.items():
        for name, cell in zip(COLUMNS, cells, strict=True):
            assert three(results[name], keys[measure]) == cell, (measure, name)


def test_the_documented_means_and_intervals_are_the_committed_csvs(tmp_path):
    computed, _ = analysed(tmp_path, list(range(1, 11)))
    documented = documented_table()
    assert sorted(documented) == [100, 250, 500, 750, 1000]
    for generation, cells in documented.items():
        for name, (mean, low, high) in zip(COLUMNS, cells, strict=True):
            row = computed[(name, generation)]
            assert int(row["trials"]) == 10
            assert three(row, "best_fitness") == (mean, low, high), (name, generation)
