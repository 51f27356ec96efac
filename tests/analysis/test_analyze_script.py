"""End to end: scripts/analyze.py on a tiny multirun writes every table and figure."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy import stats

from .helpers import reference_rank_sum_p
from .synthetic import simulate_history, write_champions, write_run_json

ROOT = Path(__file__).resolve().parents[2]


def make_multirun(root: Path) -> Path:
    multi = root / "multirun"
    # morph: run.json, one history file, champions
    d = multi / "0"
    write_run_json(d, "morph", [1, 2, 3, 4], threshold=0.2)
    write_champions(d, simulate_history(d / "history.parquet", seeds=(1, 2, 3, 4),
                                        generations=12, population=5, rng_seed=1))
    # none: only a Hydra config with nested groups, history as a directory of parts
    d = multi / "1"
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "config.yaml").write_text(
        "protection:\n  name: none\nthreshold: 0.2\nresolution: low\n")
    (d / "history.parquet").mkdir()
    write_champions(d, simulate_history(d / "history.parquet" / "part-0.parquet",
                                        seeds=(1, 2, 3, 4), generations=12, population=5,
                                        protection="none", rng_seed=2))
    # control: one treatment split over two run directories
    for i, seeds in ((2, (1, 2)), (3, (3, 4))):
        d = multi / str(i)
        write_run_json(d, "control", seeds)
        write_champions(d, simulate_history(d / "history.parquet", seeds=seeds,
                                            generations=12, population=5, rng_seed=i))
    return multi


# The run directories of each treatment in make_multirun.
TREATMENT_DIRS = {"morph t=0.2 R=5": ["0"], "none R=5": ["1"], "control R=5": ["2", "3"]}


def best_by_generation(multi: Path, dirs: list[str]) -> dict[int, dict[int, float]]:
    """{seed: {generation: best fitness}}, straight from the Parquet rows (the reference)."""
    out: dict[int, dict[int, float]] = {}
    for d in dirs:
        t = pq.read_table(multi / d / "history.parquet",
                          columns=["trial", "generation", "fitness"]).to_pydict()
        for seed, g, f in zip(t["trial"], t["generation"], t["fitness"], strict=True):
            gens = out.setdefault(seed, {})
            gens[g] = max(gens.get(g, -np.inf), f)
    return out


def analyze(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "analyze.py"), *map(str, args)],
                          env={**os.environ, "PYTHONPATH": str(ROOT)},  # this checkout's torchsoft
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory) -> tuple[Path, Path]:
    """(the multirun, the output folder) of one analyze.py run."""
    root = tmp_path_factory.mktemp("analyse")
    multi = make_multirun(root)
    out = root / "out"
    proc = analyze(multi, "--out", out, "--generations", "5", "-1", "--within", "2", "-1",
                   "--resamples", "200", "--waterfall-trial", "2", "--top", "3",
                   "--ci-points", "5")
    assert proc.returncode == 0, proc.stderr
    return multi, out


def test_analyze_writes_every_output(analysed):
    _, out = analysed
    treatments = ["control_R5", "morph_t0.2_R5", "none_R5"]
    expected = ["results.md", "results.csv", "trials.csv", "pvalues.csv", "best_fitness.csv",
                "best_by_generation.csv", "fitness.png"]
    expected += [f"waterfall_{t}.png" for t in treatments]
    expected += [f"morphologies_{t}.png" for t in treatments]
    for name in expected:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    with open(out / "results.csv") as f:
        results = list(csv.DictReader(f))
    assert [r["treatment"] for r in results] == ["control R=5", "morph t=0.2 R=5", "none R=5"]
    assert all(r["trials"] == "4" and r["generation"] == "11" for r in results)
    with open(out / "pvalues.csv") as f:
        pvalues = list(csv.DictReader(f))
    assert len(pvalues) == 3 * 2 + 3  # pairs at two generations, and one within each
    with open(out / "best_fitness.csv") as f:
        assert sum(1 for _ in csv.DictReader(f)) == 3 * 12
    md = (out / "results.md").read_text()
    assert "| morph t=0.2 R=5 | 4 |" in md and "Within a treatment" in md
    within = [ln for ln in md.split("Within a treatment")[1].splitlines() if ln.startswith("| ")]
    assert len(within) == 2 + 3 and all(ln.count("[") == 1 for ln in within[2:])  # gain [CI]
    assert "| morphological overtakes | controller overtakes |" in md


def test_analyze_numbers_match_the_rows(analysed):
    """The tables' means and p-values equal a direct computation from the Parquet rows."""
    multi, out = analysed
    best = {t: best_by_generation(multi, dirs) for t, dirs in TREATMENT_DIRS.items()}

    def at(t, g):  # [4] per-trial best at generation g, by seed
        return np.array([best[t][seed][g] for seed in sorted(best[t])])

    with open(out / "results.csv") as f:
        results = {r["treatment"]: r for r in csv.DictReader(f)}
    for t in TREATMENT_DIRS:
        assert float(results[t]["best_fitness"]) == pytest.approx(at(t, 11).mean(), rel=1e-12)
    with open(out / "best_fitness.csv") as f:
        curve = {(r["treatment"], int(r["generation"])): float(r["mean"])
                 for r in csv.DictReader(f)}
    for t in TREATMENT_DIRS:
        for g in range(12):
            assert curve[t, g] == pytest.approx(at(t, g).mean(), rel=1e-12)
    with open(out / "pvalues.csv") as f:
        pvalues = list(csv.DictReader(f))
    checked = 0
    for r in pvalues:
        if r["test"] == "between":
            g = int(r["a_generation"])
            want = reference_rank_sum_p(at(r["a"], g), at(r["b"], g))
        else:
            want = reference_rank_sum_p(at(r["a"], 2), at(r["a"], 11))
            # each trial's own gain from generation 2 to 11, paired by seed
            gain = at(r["a"], 11) - at(r["a"], 2)
            ci = stats.bootstrap((gain,), np.mean, n_resamples=200, method="BCa",
                                 rng=np.random.default_rng(0)).confidence_interval
            assert float(r["gain"]) == pytest.approx(gain.mean(), rel=1e-12), r
            assert float(r["gain_low"]) == pytest.approx(ci.low, rel=1e-9), r
            assert float(r["gain_high"]) == pytest.approx(ci.high, rel=1e-9), r
        assert float(r["p"]) == pytest.approx(want, rel=1e-9), r
        checked += 1
    assert checked == 9
    # best_by_generation.csv and its table in results.md: each --generations entry
    with open(out / "best_by_generation.csv") as f:
        by_gen = {(r["treatment"], int(r["generation"])): r for r in csv.DictReader(f)}
    assert sorted({g for _, g in by_gen}) == [5, 11]
    md = (out / "results.md").read_text()
    assert "## Mean best fitness by generation (95% bootstrap CI)" in md
    for t in TREATMENT_DIRS:
        for g in (5, 11):
            r = by_gen[t, g]
            assert float(r["best_fitness"]) == pytest.approx(at(t, g).mean(), rel=1e-12)
            low, high = float(r["best_fitness_low"]), float(r["best_fitness_high"])
            assert low <= float(r["best_fitness"]) <= high and low < high
    row = next(ln for ln in md.splitlines() if ln.startswith("| 5 | "))
    assert row.count("[") == 3  # a mean [low, high] per treatment
    # The synthetic treatments differ, so a table that mixed them up would show it.
    assert len({round(float(r["best_fitness"]), 9) for r in results.values()}) == 3


def test_trials_csv_holds_each_trials_values_behind_the_table(analysed):
    """trials.csv: one row per trial at the table's generation; its best fitness is the
    trial's from the Parquet rows, and its columns average to results.csv's means."""
    multi, out = analysed
    with open(out / "trials.csv") as f:
        trials = list(csv.DictReader(f))
    with open(out / "results.csv") as f:
        results = {r["treatment"]: r for r in csv.DictReader(f)}
    assert len(trials) == 3 * 4
    for t, dirs in TREATMENT_DIRS.items():
        best = best_by_generation(multi, dirs)
        rows = [r for r in trials if r["treatment"] == t]
        assert [int(r["seed"]) for r in rows] == [1, 2, 3, 4]
        assert all(r["generation"] == "11" for r in rows)
        for r in rows:
            assert float(r["best_fitness"]) == best[int(r["seed"])][11]
        for col in ("best_fitness", "overtakes", "controller_overtakes",
                    "best_so_far_morphologies"):
            mean = np.mean([float(r[col]) for r in rows])
            assert mean == pytest.approx(float(results[t][col]), rel=1e-12), (t, col)
    assert sum(int(r["best_so_far_morphologies"]) for r in trials) > len(trials)


def test_duplicate_trials_are_one_clean_line_each(tmp_path):
    multi = make_multirun(tmp_path)
    shutil.copytree(multi / "0", multi / "4")  # the same morph trials 1-4 again
    proc = analyze(multi, "--out", tmp_path / "out", "--resamples", "50", "--ci-points", "3")
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if "appears twice" in line]
    assert [line.split(": trial ")[1].split()[0] for line in lines] == ["1", "2", "3", "4"]
    assert all(line.startswith("analyze: warning: morph t=0.2 R=5: trial ") for line in lines)
    assert "UserWarning" not in proc.stderr and "warnings.warn" not in proc.stderr


def test_help_cites_the_paper_and_the_readme():
    proc = analyze("--help")
    assert proc.returncode == 0
    assert "SPEC" not in proc.stdout
    assert "Cheney" in proc.stdout and "README" in proc.stdout


def test_a_path_that_does_not_exist_is_an_error_that_creates_nothing(tmp_path):
    missing = tmp_path / "no-such-run"
    proc = analyze(missing)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"error: paths: {str(missing)!r} does not exist"
    assert not missing.exists() and list(tmp_path.iterdir()) == []


def test_one_trial_gives_no_statistics_and_says_so(tmp_path):
    runs = tmp_path / "runs"
    for i, protection in enumerate(("morph", "none")):
        d = runs / str(i)
        write_run_json(d, protection, [1])
        simulate_history(d / "history.parquet", seeds=(1,), generations=6, population=5,
                         protection=protection, rng_seed=i)
    out = tmp_path / "out"
    proc = analyze(runs, "--out", out, "--resamples", "50", "--ci-points", "3")
    assert proc.returncode == 0, proc.stderr
    warned = [line for line in proc.stderr.splitlines() if "one trial gives no statistics" in line]
    assert len(warned) == 2 and warned[0].startswith("analyze: warning: "), proc.stderr
    md = (out / "results.md").read_text()
    assert "One trial gives no statistics: morph t=0 R=5, none R=5 have a single trial" in md
    with open(out / "pvalues.csv") as f:
        assert all(row["p"] == "nan" for row in csv.DictReader(f))  # no p from samples of 1
    assert "p n/a" in md


def test_results_and_the_readme_cite_the_paper_not_an_absent_spec(analysed):
    _, out = analysed
    md = (out / "results.md").read_text()
    assert "SPEC" not in md and "Cheney et al. 2018" in md
    assert "SPEC" not in (ROOT / "README.md").read_text()
    # nor does the package (help(ts) and every docstring): the repository has no SPEC
    cited = [str(p.relative_to(ROOT)) for p in (ROOT / "torchsoft").rglob("*.py")
             if "SPEC" in p.read_text()]
    assert cited == []
