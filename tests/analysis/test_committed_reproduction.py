"""REPRODUCTION.md's 1000-generation table is what scripts/analyze.py computes from the
CSVs committed beside it (docs/reproduction/vx1-1000), so the two cannot drift apart."""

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


def documented_table() -> dict[int, list[tuple[str, str, str]]]:
    """generation -> [(mean, low, high)] per column, from the first section's table."""
    text = (ROOT / "REPRODUCTION.md").read_text()
    section = text.split("\n## ")[1]
    table = section.split("**Mean best fitness**")[1].split("\n\n")[1]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0].isdigit():
            rows[int(cells[0])] = [CELL.fullmatch(c).groups() for c in cells[1:4]]
    return rows


def test_the_documented_means_and_intervals_are_the_committed_csvs(tmp_path):
    csvs = [str(DATA / f"seed{s}-generations.csv.gz") for s in range(1, 11)]
    subprocess.run([sys.executable, str(ROOT / "scripts" / "analyze.py"), "--from-csv", *csvs,
                    "-o", str(tmp_path), "--generations", "100,250,500,750,1000"],
                   check=True, capture_output=True, cwd=ROOT)
    computed = {(r["treatment"], int(r["generation"])): r
                for r in csv.DictReader((tmp_path / "best_by_generation.csv").open())}
    documented = documented_table()
    assert sorted(documented) == [100, 250, 500, 750, 1000]
    for generation, cells in documented.items():
        for name, (mean, low, high) in zip(COLUMNS, cells, strict=True):
            row = computed[(name, generation)]
            assert int(row["trials"]) == 10
            got = tuple(f"{float(row[k]):.2f}" for k in
                        ("best_fitness", "best_fitness_low", "best_fitness_high"))
            assert got == (mean, low, high), (name, generation)
