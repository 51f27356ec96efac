"""Analysis of evolution runs: the statistics and figures of Cheney et al. (2018).

Reads only the files a run writes (torchsoft/evolution/run.py): ``history.parquet``, ``run.json``
(or ``.hydra/config.yaml``) and ``champions/*.npz``. Data flows:

    runs (find, treatment) -> history (columns) -> measures, overtakes (per trial)
    -> summary (per treatment) -> statistics -> report (tables), figures (PNG)
                                 <-> generations (the per-trial, per-generation CSV)

paper holds the paper's published R=5 numbers (Table 1, the distances at 1000 and 5000)
that report and figures set ours beside. ``scripts/analyze.py`` is the command line over
these functions.
"""

from torchsoft.analysis.champions import Champion, champion_at, read_champion_file, read_champions
from torchsoft.analysis.figures import (
    morph_colors,
    plot_fitness_curves,
    plot_morphology_grid,
    plot_waterfall,
)
from torchsoft.analysis.generations import read_generations_csv, write_generations_csv
from torchsoft.analysis.history import History, read_history
from torchsoft.analysis.measures import (
    age_zero_groups,
    age_zero_points,
    best_per_generation,
    best_rows,
    best_so_far_holders,
    best_so_far_turnover,
    morphological_age,
    turnover_generations,
)
from torchsoft.analysis.overtakes import (
    Overtakes,
    controller_overtakes,
    lineage_overtakes,
    morphological_overtakes,
)
from torchsoft.analysis.report import (
    fitness_curve,
    generation_rows,
    pairwise_rows,
    results_markdown,
    results_rows,
    trial_rows,
    verdict_lines,
    within_rows,
    write_csv,
)
from torchsoft.analysis.runs import (
    RunInfo,
    Treatment,
    find_run_dirs,
    read_run_info,
    read_run_infos,
)
from torchsoft.analysis.statistics import (
    MeanCI,
    Trend,
    grouped_linear_trend,
    linear_trend,
    mean_ci,
    rank_sum_p,
)
from torchsoft.analysis.summary import (
    TreatmentSummary,
    TrialSummary,
    Waterfall,
    combine_trials,
    summarize_runs,
    summarize_trial,
)

__all__ = [
    "Champion",
    "History",
    "MeanCI",
    "Overtakes",
    "RunInfo",
    "Treatment",
    "TreatmentSummary",
    "TrialSummary",
    "Trend",
    "Waterfall",
    "age_zero_groups",
    "age_zero_points",
    "best_per_generation",
    "best_rows",
    "best_so_far_holders",
    "best_so_far_turnover",
    "champion_at",
    "combine_trials",
    "controller_overtakes",
    "find_run_dirs",
    "fitness_curve",
    "grouped_linear_trend",
    "lineage_overtakes",
    "linear_trend",
    "mean_ci",
    "morph_colors",
    "morphological_age",
    "morphological_overtakes",
    "generation_rows",
    "pairwise_rows",
    "verdict_lines",
    "plot_fitness_curves",
    "plot_morphology_grid",
    "plot_waterfall",
    "rank_sum_p",
    "read_champion_file",
    "read_champions",
    "read_generations_csv",
    "read_history",
    "read_run_info",
    "read_run_infos",
    "results_markdown",
    "results_rows",
    "summarize_runs",
    "summarize_trial",
    "trial_rows",
    "turnover_generations",
    "within_rows",
    "write_csv",
    "write_generations_csv",
]
