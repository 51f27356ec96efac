"""generations.csv.gz: its numbers are the histories' own, and ``analyze.py --from-csv``
redraws the tables from it (pooling batches of seeds) with the run directories' numbers."""

from __future__ import annotations

import csv
import gzip
import importlib.util
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from torchsoft.analysis import read_history, read_run_info, summarize_runs
from torchsoft.analysis.generations import COLUMNS, read_generations_csv, write_generations_csv
from torchsoft.analysis.history import BODY, CONTROL

from .helpers import A, B, C, as_dicts, reference_overtakes
from .synthetic import simulate_history, write_history, write_run_json
from .test_summary import reference_turnover

ROOT = Path(__file__).resolve().parents[2]
FAST = ["--resamples", "200", "--ci-points", "5"]
TABLES = ("results.md", "results.csv", "trials.csv", "pvalues.csv", "best_fitness.csv")


@pytest.fixture(scope="module")
def analyze_main():
    spec = importlib.util.spec_from_file_location("analyze_script", ROOT / "scripts" / "analyze.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def read_rows(path: Path) -> list[dict[str, str]]:
    with gzip.open(path, "rt", newline="") as f:
        return list(csv.DictReader(f))


def make_batch(root: Path, seeds: tuple[int, ...], rng: int, generations: int = 12) -> Path:
    """Runs of morph and none with ``seeds``; the none trials split over two run dirs."""
    d = root / "morph"
    write_run_json(d, "morph", seeds, threshold=0.2)
    simulate_history(d / "history.parquet", seeds=seeds, generations=generations,
                     population=6, rng_seed=rng, diverge_rate=0.05, fitness_step=0.25)
    half = len(seeds) // 2
    for i, part in enumerate((seeds[:half], seeds[half:])):
        d = root / f"none{i}"
        write_run_json(d, "none", part)
        simulate_history(d / "history.parquet", seeds=part, generations=generations,
                         population=6, protection="none", rng_seed=rng + 10 + i)
    return root


def reference_trial(h) -> dict[int, dict[str, float]]:
    """{generation: column -> value} of one trial's rows, by plain loops over the rows."""
    rows = list(zip(h.generation.tolist(), h.id.tolist(), h.parent_id.tolist(),
                    h.mutation.tolist(), h.age.tolist(), h.fitness.tolist(), strict=True))
    first: dict[int, tuple[int, int, int]] = {}  # id -> (birth generation, parent, kind)
    for g, i, p, kind, _, _ in rows:
        first.setdefault(i, (g, p, kind))

    def body_birth(i: int) -> int:
        while first[i][2] == CONTROL and first[i][1] in first:
            i = first[i][1]
        return first[i][0]

    out = {}
    for g in sorted(set(h.generation.tolist())):
        here = [r for r in rows if r[0] == g]
        fit, neg_id = max((r[5], -r[1]) for r in here)
        best = next(r for r in here if r[1] == -neg_id)
        zero = [r[5] for r in here if r[4] == 0 and math.isfinite(r[5])]
        cut = h.select(h.generation <= g)
        holders, _ = reference_turnover(cut.generation.tolist(), cut.id.tolist(),
                                        cut.morph_id.tolist(), cut.fitness.tolist())
        out[g] = {
            "best_fitness": fit,
            "best_age": best[4] if math.isfinite(fit) else math.nan,
            "best_morph_age": g - body_birth(best[1]) if math.isfinite(fit) else math.nan,
            "overtakes": len(reference_overtakes(cut, BODY, CONTROL)),
            "controller_overtakes": len(reference_overtakes(cut, CONTROL, BODY)),
            "best_so_far_morphologies": len(holders),
            "age0_n": len(zero),
            "age0_mean": np.mean(zero) if zero else math.nan,
            "age0_m2": float(np.sum((np.array(zero) - np.mean(zero)) ** 2)) if zero else math.nan,
        }
    return out


def value(text: str) -> float:
    return float(text) if text else math.nan


def test_every_column_equals_a_plain_loop_over_the_history(tmp_path, analyze_main):
    runs = make_batch(tmp_path / "runs", (1, 2, 3, 4), rng=5)
    assert analyze_main([str(runs), "-o", str(tmp_path / "out"), *FAST]) == 0
    rows = read_rows(tmp_path / "out" / "generations.csv.gz")
    assert list(rows[0]) == list(COLUMNS)
    assert len(rows) == 2 * 4 * 12
    got = {(r["protection"], int(r["seed"]), int(r["generation"])): r for r in rows}
    counted = {"overtakes": 0, "controller_overtakes": 0}
    for d in sorted(runs.iterdir()):
        protection = read_run_info(d).treatment.protection
        for seed, h in read_history(d).trial_slices():
            for g, want in reference_trial(h).items():
                r = got[protection, seed, g]
                assert r["treatment"] == ("morph t=0.2 R=5" if protection == "morph"
                                          else "none R=5")
                for column, v in want.items():
                    if column == "age0_m2":
                        assert value(r[column]) == pytest.approx(v, abs=1e-12, nan_ok=True)
                    else:
                        assert value(r[column]) == pytest.approx(v, rel=1e-15, nan_ok=True), (
                            protection, seed, g, column)
            counted["overtakes"] += want["overtakes"]
            counted["controller_overtakes"] += want["controller_overtakes"]
    # The synthetic runs exercise what the columns count.
    assert counted["overtakes"] > 0 and counted["controller_overtakes"] > 0


def test_a_hand_made_trial_gives_the_known_row_values(tmp_path):
    """0 diverges at birth; its controller child 1 (2.0) is the best from generation 1,
    with 0's body; 1's body child 2 (1.0, age 0) is the age-0 point of generation 2; 1's
    body child 3 (3.0) inherits 1's recorded age but has a new body at generation 3."""
    rows = [(0, 0, -1, A, "init", 0, -math.inf),
            (1, 0, -1, A, "init", 1, -math.inf), (1, 1, 0, A, "control", 1, 2.0),
            (2, 1, 0, A, "control", 2, 2.0), (2, 2, 1, B, "body", 0, 1.0),
            (3, 1, 0, A, "control", 3, 2.0), (3, 3, 1, C, "body", 3, 3.0)]
    run = tmp_path / "run"
    write_run_json(run, "control", [7])
    write_history(run / "history.parquet", as_dicts(rows, trial=7))
    path = write_generations_csv(summarize_runs([read_run_info(run)]), tmp_path / "g.csv")
    with open(path) as f:
        got = [{k: r[k] for k in ("generation", "best_fitness", "best_age", "best_morph_age",
                                  "best_so_far_morphologies", "age0_n", "age0_mean", "age0_m2")}
               for r in csv.DictReader(f)]
    assert got == [
        dict(generation="0", best_fitness="-inf", best_age="", best_morph_age="",
             best_so_far_morphologies="0", age0_n="0", age0_mean="", age0_m2=""),
        dict(generation="1", best_fitness="2.0", best_age="1", best_morph_age="1",
             best_so_far_morphologies="1", age0_n="0", age0_mean="", age0_m2=""),
        dict(generation="2", best_fitness="2.0", best_age="2", best_morph_age="2",
             best_so_far_morphologies="1", age0_n="1", age0_mean="1.0", age0_m2="0.0"),
        dict(generation="3", best_fitness="3.0", best_age="3", best_morph_age="0",
             best_so_far_morphologies="2", age0_n="0", age0_mean="", age0_m2=""),
    ]


def test_the_age0_trend_from_the_csv_is_linregress_of_the_points(tmp_path, analyze_main):
    runs = make_batch(tmp_path / "runs", (1, 2, 3, 4), rng=6, generations=20)
    assert analyze_main([str(runs), "-o", str(tmp_path / "out"), *FAST,
                         "--generations", "9"]) == 0
    h = read_history(runs / "morph")
    keep = (h.age == 0) & np.isfinite(h.fitness) & (h.generation <= 9)
    want = stats.linregress(h.generation[keep], h.fitness[keep])
    (morph,) = [s for s in read_generations_csv([tmp_path / "out" / "generations.csv.gz"]).values()
                if s.treatment.protection == "morph"]
    trend = morph.age_zero_trend(9)
    assert trend.n == int(keep.sum()) > 20
    assert trend.slope == pytest.approx(want.slope, rel=1e-9)
    assert trend.p == pytest.approx(want.pvalue, rel=1e-7)
    assert morph.seeds.tolist() == [1, 2, 3, 4]


def test_from_csv_gives_the_tables_of_the_run_directories(tmp_path, analyze_main):
    runs = make_batch(tmp_path / "runs", (1, 2, 3, 4), rng=7)
    direct, again = tmp_path / "direct", tmp_path / "again"
    assert analyze_main([str(runs), "--out", str(direct), *FAST,
                         "--generations", "3", "7", "11", "--within", "2", "-1"]) == 0
    assert analyze_main(["--from-csv", str(direct / "generations.csv.gz"), "-o", str(again),
                         *FAST, "--generations", "3,7,11", "--within", "2", "-1"]) == 0
    for name in (*TABLES, "generations.csv.gz"):
        assert (again / name).read_bytes() == (direct / name).read_bytes(), name
    assert (again / "fitness.png").stat().st_size > 0
    assert not list(again.glob("waterfall_*.png")) and list(direct.glob("waterfall_*.png"))
    # An uncompressed copy reads the same.
    plain = tmp_path / "plain.csv"
    plain.write_bytes(gzip.decompress((direct / "generations.csv.gz").read_bytes()))
    assert analyze_main(["--from-csv", str(plain), "-o", str(tmp_path / "plain"), *FAST,
                         "--generations", "3,7,11", "--within", "2", "-1"]) == 0
    assert ((tmp_path / "plain" / "results.csv").read_bytes()
            == (direct / "results.csv").read_bytes())


def test_pooling_two_batches_equals_analysing_their_runs_together(tmp_path, analyze_main):
    first = make_batch(tmp_path / "batch1", (1, 2), rng=1)
    second = make_batch(tmp_path / "batch2", (3, 4), rng=2)
    opts = [*FAST, "--generations", "5", "-1"]
    for batch in (first, second):
        assert analyze_main([str(batch), "-o", str(batch / "analysis"), *opts]) == 0
    together, pooled = tmp_path / "together", tmp_path / "pooled"
    assert analyze_main([str(first), str(second), "-o", str(together), *opts]) == 0
    assert analyze_main(["--from-csv", str(first / "analysis" / "generations.csv.gz"),
                         str(second / "analysis" / "generations.csv.gz"), "-o", str(pooled),
                         *opts]) == 0
    for name in (*TABLES, "generations.csv.gz"):
        assert (pooled / name).read_bytes() == (together / name).read_bytes(), name
    with open(pooled / "results.csv") as f:
        assert [r["trials"] for r in csv.DictReader(f)] == ["4", "4"]


def test_a_seed_in_two_files_is_refused(tmp_path, analyze_main, capsys):
    runs = make_batch(tmp_path / "runs", (1, 2), rng=3)
    assert analyze_main([str(runs), "-o", str(tmp_path / "a"), *FAST]) == 0
    shutil.copy(tmp_path / "a" / "generations.csv.gz", tmp_path / "copy.csv.gz")
    capsys.readouterr()
    out = tmp_path / "out"
    rc = analyze_main(["--from-csv", str(tmp_path / "a" / "generations.csv.gz"),
                       str(tmp_path / "copy.csv.gz"), "-o", str(out), *FAST])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not out.exists()
    assert err.startswith("error: morph t=0.2 R=5: seed 1 is in both "), err
    assert "copy.csv.gz" in err and len(err.splitlines()) == 1


def test_a_generation_beyond_the_data_is_an_error_naming_generations(tmp_path, analyze_main,
                                                                      capsys):
    runs = make_batch(tmp_path / "runs", (1, 2), rng=4)
    assert analyze_main([str(runs), "-o", str(tmp_path / "a"), *FAST]) == 0
    capsys.readouterr()
    out = tmp_path / "out"
    for source in (["--from-csv", str(tmp_path / "a" / "generations.csv.gz")], [str(runs)]):
        rc = analyze_main([*source, "-o", str(out), *FAST, "--generations", "5,250"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and not out.exists()
        assert err.startswith("error: --generations 250: "), err
        assert "recorded 0 to 11" in err
    rc = analyze_main(["--from-csv", str(tmp_path / "a" / "generations.csv.gz"), "-o", str(out),
                       *FAST, "--within", "2", "40"])
    assert rc == 2 and capsys.readouterr().err.startswith("error: --within 40: ")


def test_help_says_the_waterfall_cannot_come_from_the_csv(analyze_main, capsys):
    with pytest.raises(SystemExit):
        analyze_main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--from-csv" in text
    assert "cannot draw the waterfall or the morphology grid" in text
