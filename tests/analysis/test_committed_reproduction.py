"""REPRODUCTION.md's tables are what scripts/analyze.py computes from the CSVs committed
beside them, so the two cannot drift apart: the pooled Table 1 section over every committed
seed at 1000 generations (docs/reproduction/vx1-1000) and over the seeds run on to 5000
(docs/reproduction/vx1-5000), and the ten-trial section."""

from __future__ import annotations

import csv
import gzip
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "reproduction" / "vx1-1000"
DATA_5000 = ROOT / "docs" / "reproduction" / "vx1-5000"
GENERATIONS_5000 = "100,250,500,1000,2000,3000,4000,5000"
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
    pooled = section("Table 1 at the paper's scale").split(AT_5000)[0]
    assert pooled.startswith(f"Table 1 at the paper's scale: {len(seeds)} trials at 1000 "
                             f"generations, {len(seeds_5000())} at 5000")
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


AT_5000 = "\n### At 5000 generations"


def seeds_5000() -> list[int]:
    return sorted(int(p.name.split("-")[0].removeprefix("seed"))
                  for p in DATA_5000.glob("seed*-generations.csv.gz"))


def test_the_5000_generation_tables_are_analyze_pys_on_the_committed_csvs(tmp_path):
    """Every table line of the section's 5000-generation part is a line of the results.md
    that analyze.py writes from the committed 5000-generation CSVs: the mean best distance
    by generation, Table 1 beside the paper's, and the gain from 1000 to 5000."""
    seeds = seeds_5000()
    assert len(seeds) >= 2
    csvs = [str(DATA_5000 / f"seed{s}-generations.csv.gz") for s in seeds]
    subprocess.run([sys.executable, str(ROOT / "scripts" / "analyze.py"), "--from-csv", *csvs,
                    "-o", str(tmp_path), "--generations", GENERATIONS_5000,
                    "--within", "1000", "5000", "--paper-points"],
                   check=True, capture_output=True, cwd=ROOT)
    results_md = set((tmp_path / "results.md").read_text().splitlines())
    part = section("Table 1 at the paper's scale").split(AT_5000)[1].split("\n### ")[0]
    assert part.startswith(f" ({len(seeds)} trials a treatment")
    tables = [t for t in part.split("\n\n") if t.startswith("|")]  # the tables, whole
    headers = ("| generation | control R=5 | morph t=0 R=5 | none R=5 |",
               "| measure | none R=5 | morph t=0 R=5 | control R=5 "
               "| the paper at 5000 (none / morph / control) |",
               "| treatment | g1 | g2 | mean at g1 | mean at g2 | gain | p |")
    drawn = {h: t.splitlines() for t in tables for h in headers if t.startswith(h + "\n")}
    assert sorted(drawn) == sorted(headers)
    assert [len(drawn[h]) for h in headers] == [2 + 8, 2 + 4, 2 + 3]
    for lines in drawn.values():
        for line in lines:
            assert line in results_md, line
    rank = [ln for ln in part.splitlines() if ln.startswith("Rank-sum p at generation 5000")]
    assert len(rank) == 1 and rank[0] in results_md


def test_the_5000_generation_runs_continue_the_1000_generation_ones_exactly():
    """Each seed run on to 5000 generations resumed its 1000-generation run: its rows up to
    generation 1000 are those of the 1000-generation CSV, value for value."""
    for seed in seeds_5000():
        rows = {}
        for data in (DATA, DATA_5000):
            with gzip.open(data / f"seed{seed}-generations.csv.gz", "rt") as f:
                rows[data] = [r for r in csv.DictReader(f) if int(r["generation"]) <= 1000]
        assert len(rows[DATA]) == 3 * 1001
        assert rows[DATA_5000] == rows[DATA], seed
