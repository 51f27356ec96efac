"""Analyse evolution runs: the tables and figures of Cheney, Bongard, SunSpiral & Lipson 2018,
"Scalable co-optimization of morphology and control in embodied machines" (J. R. Soc.
Interface 15: 20170937). The measures are described in the README's "Analysis" section.

    python scripts/analyze.py multirun/2026-12-13/10-00-00 [more run or multirun dirs]
        [--out DIR] [--generations 1000 -1] [--within 1000 -1] [--waterfall-trial SEED]
        [--morph-generations ...] [--top 10] [--resamples 2000] [--ci-points 300]
    python scripts/analyze.py --from-csv batch1/generations.csv.gz [batch2/... ...] -o DIR
        [--generations 100,250,500,750,1000] [--within ...] [--resamples ...] ...

Writes to --out / -o (default ``<first path>/analysis``; with --from-csv, ``analysis/``
beside the first CSV):

    results.md            the results tables (treatments; p-values between and within;
                          with --paper-points, the Table 1 measures beside the paper's)
    results.csv           one row per treatment at the last --generations entry: best
                          fitness, lineage overtakes (morphological, controller), best-so-far
                          morphologies and the age-0 trend, each counted up to that generation
    trials.csv            one row per trial at that generation: the values behind
                          results.csv, for pooling batches analysed apart
    generations.csv.gz    one row per treatment, seed and generation: best fitness, the
                          best's age and morphological age, cumulative overtakes and
                          best-so-far morphologies, and the age-0 fitness groups (count,
                          mean, squared deviations); all that the tables and fitness.png
                          need (columns: torchsoft/analysis/generations.py)
    pvalues.csv           rank-sum p-values, between treatments and within each (with
                          each treatment's mean gain from --within G1 to G2 and its CI)
    best_by_generation.csv  mean best fitness with its CI at each --generations entry
                          (a table in results.md when there are several)
    best_fitness.csv      mean best fitness per generation and treatment, with CI columns
    fitness.png           mean best fitness over generations, CI bands, per treatment
    waterfall_<t>.png     the rainbow waterfall of one trial per treatment
    morphologies_<t>.png  best bodies of the top trials at --morph-generations (needs
                          champions/*.npz in the run directories)

Generations may be negative: -1 is each treatment's last recorded generation; a list may
also be comma-separated (100,250,500). A generation some treatment did not record is an error.

--from-csv pools generations.csv(.gz) files (batches of different seeds; a treatment and
seed in two files is an error) and writes the same tables, trials.csv, best_fitness.csv,
fitness.png and the pooled generations.csv.gz from them alone, with the numbers the run
directories give. It cannot draw the waterfall or the morphology grid: those need every
individual's rows (history.parquet) and the champion files, which the compact CSV does not
hold; --waterfall-trial, --morph-generations and --top are ignored there.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from torchsoft.analysis import (
    Treatment,
    TreatmentSummary,
    champion_at,
    find_run_dirs,
    fitness_curve,
    generation_rows,
    pairwise_rows,
    plot_fitness_curves,
    plot_morphology_grid,
    plot_waterfall,
    read_champions,
    read_generations_csv,
    read_run_infos,
    results_markdown,
    results_rows,
    summarize_runs,
    trial_rows,
    within_rows,
    write_csv,
    write_generations_csv,
)
from torchsoft.analysis.paper import BEST_DISTANCE_R5
from torchsoft.analysis.report import FEW_TRIALS


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("paths", nargs="*", type=Path, help="run directories or multirun directories")
    p.add_argument("--from-csv", nargs="+", type=Path, default=None, metavar="FILE",
                   help="analyse generations.csv(.gz) files (pooled) instead of run "
                        "directories; no waterfall or morphology grid (see above)")
    p.add_argument("-o", "--out", type=Path, default=None, help="output directory")
    p.add_argument("--generations", type=_generation_list, nargs="+", default=[[-1]],
                   help="generations for the between-treatment tests, space- or "
                        "comma-separated; the last one is the table's generation "
                        "(default: -1, the last)")
    p.add_argument("--within", type=int, nargs=2, metavar=("G1", "G2"), default=None,
                   help="within-treatment test from G1 to G2 (default: 20%% of the run to "
                        "the end, i.e. 1000 -> 5000 for the paper)")
    p.add_argument("--waterfall-trial", type=int, default=None,
                   help="seed of the waterfall trial (default: each treatment's smallest)")
    p.add_argument("--morph-generations", type=int, nargs="+", default=None,
                   help="rows of the morphology grid (default: --generations)")
    p.add_argument("--top", type=int, default=10, help="trials per morphology-grid row")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples")
    p.add_argument("--confidence", type=float, default=0.95, help="CI level")
    p.add_argument("--ci-points", type=int, default=300,
                   help="generations at which the fitness curve's CI is bootstrapped")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument("--paper-points", action="store_true",
                   help="mark the paper's R=5 mean best distances (generations 1000 and "
                        "5000) on fitness.png, for none, control and morph without "
                        "threshold, and set its Table 1 beside ours in results.md")
    args = p.parse_args(argv)
    args.generations = [g for part in args.generations for g in part]
    return args


def _generation_list(text: str) -> list[int]:
    """``"100,250,-1"`` -> [100, 250, -1]."""
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a generation or list of them: {text!r}") from None


def _count(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _one_line(message, category, filename, lineno, file=None, line=None) -> None:
    """Show a warning as one ``analyze: warning: ...`` line (no category, no source line)."""
    print(f"analyze: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with warnings.catch_warnings():  # restores the usual display afterwards
        warnings.showwarning = _one_line
        return analyze(args)


def analyze(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    from_csv = args.from_csv is not None
    if from_csv == bool(args.paths):
        print("error: give run directories, or --from-csv FILE..., not both"
              if from_csv else "error: give run directories, or --from-csv FILE...",
              file=sys.stderr)
        return 2
    try:  # nothing is written before the inputs are read and the generations checked
        if from_csv:
            summaries = read_generations_csv(args.from_csv)
            source = f"{len(args.from_csv)} CSV file(s)"
        else:
            dirs = find_run_dirs(args.paths)
            runs = [info for d in dirs for info in read_run_infos(d)]
            summaries = summarize_runs(runs, waterfall_seed=args.waterfall_trial)
            source = _count(len(dirs), "run directory", "run directories")
        check_generations(summaries, args.generations, "--generations")
        if args.within:
            check_generations(summaries, args.within, "--within")
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = args.out or (args.from_csv[0].parent if from_csv else args.paths[0]) / "analysis"
    out.mkdir(parents=True, exist_ok=True)
    trials = sum(len(s.seeds) for s in summaries.values())
    print(f"read {source}: {_count(len(summaries), 'treatment', 'treatments')}, "
          f"{_count(trials, 'trial', 'trials')} in {time.perf_counter() - start:.1f} s")
    for t, s in summaries.items():
        if len(s.seeds) < 2:
            warnings.warn(f"{t.label}: one trial gives no statistics (no bootstrap CI, no "
                          "rank-sum p-value); run several, e.g. trials=10", stacklevel=1)
        elif len(s.seeds) < FEW_TRIALS and len(summaries) > 1:
            warnings.warn(f"{t.label}: {len(s.seeds)} trials are too few to compare "
                          f"treatments (2 vs 2 cannot give p below 1/3); run at least "
                          f"{FEW_TRIALS} per treatment", stacklevel=1)
    ci = dict(confidence=args.confidence, n_resamples=args.resamples, seed=args.seed)

    results = results_rows(summaries, args.generations[-1], **ci)
    last = min(int(s.generations[-1]) for s in summaries.values())
    g1, g2 = args.within if args.within else (round(0.2 * last), -1)
    pvalues = pairwise_rows(summaries, args.generations) + within_rows(summaries, g1, g2, **ci)
    write_csv(results, out / "results.csv")
    write_csv(trial_rows(summaries, args.generations[-1]), out / "trials.csv")
    write_csv(pvalues, out / "pvalues.csv")
    by_generation = generation_rows(summaries, args.generations, **ci)
    write_csv(by_generation, out / "best_by_generation.csv")
    write_generations_csv(summaries, out / "generations.csv.gz")
    (out / "results.md").write_text(results_markdown(results, pvalues, by_generation,
                                                     paper=args.paper_points))

    curves, curve_rows = {}, []
    for t, s in summaries.items():
        gens, mean, ci_gens, low, high = fitness_curve(s, ci_points=args.ci_points, **ci)
        curves[t.label] = (gens, mean, ci_gens, low, high)
        at = dict(zip(ci_gens.tolist(), zip(low.tolist(), high.tolist(), strict=True),
                      strict=True))
        for g, m in zip(gens.tolist(), mean.tolist(), strict=True):
            lo, hi = at.get(g, ("", ""))
            curve_rows.append({"treatment": t.label, "generation": g, "mean": m,
                               "ci_low": lo, "ci_high": hi, "trials": len(s.seeds)})
    write_csv(curve_rows, out / "best_fitness.csv")
    refs = ({t.label: BEST_DISTANCE_R5.get(t.protection, ()) for t in summaries
             if t.resolution == 5 and (t.protection != "morph" or not t.threshold)}
            if args.paper_points else None)
    plot_fitness_curves(curves, out / "fitness.png", title="best fitness (mean, 95% CI)",
                        references=refs)
    if from_csv:
        print("from --from-csv: no waterfall or morphology grid (they need every "
              "individual's rows and the champions of the run directories)", file=sys.stderr)
    else:
        draw_run_figures(summaries, args, out)
    print((out / "results.md").read_text())
    print(f"wrote {out} in {time.perf_counter() - start:.1f} s")
    return 0


def check_generations(
    summaries: Mapping[Treatment, TreatmentSummary], generations: list[int], option: str
) -> None:
    """Raise ValueError, naming ``option``, for a generation some treatment did not record."""
    for g in generations:
        for s in summaries.values():
            try:
                s.generation_index(g)
            except ValueError:
                first, last = int(s.generations[0]), int(s.generations[-1])
                raise ValueError(
                    f"{option} {g}: {s.treatment.label} has no generation {s.resolve(g)} "
                    f"(it recorded {first} to {last})") from None


def draw_run_figures(
    summaries: Mapping[Treatment, TreatmentSummary], args: argparse.Namespace, out: Path
) -> None:
    """The waterfalls and morphology grids, which need the run directories."""
    for t, s in summaries.items():
        w = s.waterfall
        if w is None:
            print(f"{t.label}: no trial {args.waterfall_trial}; no waterfall", file=sys.stderr)
            continue
        plot_waterfall(w.generation, w.fitness, w.morph_id, out / f"waterfall_{slug(t.label)}.png",
                       individual=w.id, title=f"{t.label}, trial {w.seed}")

    morph_gens = args.morph_generations or args.generations
    for t, s in summaries.items():
        champions = read_champions(s.run_dirs)
        if not champions:
            print(f"{t.label}: no champions/*.npz; no morphology grid", file=sys.stderr)
            continue
        materials, fitness, labels, row_labels = [], [], [], []
        for gen in morph_gens:
            try:
                best = s.best_at(gen)
            except ValueError as err:
                print(f"analyze: {err}", file=sys.stderr)
                continue
            g = s.resolve(gen)
            row_m, row_f, row_l = [], [], []
            for i in np.argsort(-best, kind="stable")[: args.top]:
                c = champion_at(champions, int(s.seeds[i]), g, treatment=t)
                if c is None:
                    continue
                row_m.append(c.material)
                row_f.append(c.fitness if np.isfinite(c.fitness) else float(best[i]))
                row_l.append(f"seed {c.trial} (g{c.generation})")
            if row_m:
                materials.append(row_m)
                fitness.append(row_f)
                labels.append(row_l)
                row_labels.append(f"generation {g}")
        if materials:
            plot_morphology_grid(materials, fitness, out / f"morphologies_{slug(t.label)}.png",
                                 row_labels=row_labels, col_labels=labels,
                                 title=f"{t.label}: best bodies of the top trials")
        else:
            print(f"{t.label}: no champion at the chosen generations", file=sys.stderr)


def slug(label: str) -> str:
    """A file-name-safe form of a treatment label: ``morph t=0.2 R=5`` -> ``morph_t0.2_R5``."""
    return re.sub(r"[^A-Za-z0-9.]+", "_", label.replace("=", "")).strip("_")


if __name__ == "__main__":
    sys.exit(main())
