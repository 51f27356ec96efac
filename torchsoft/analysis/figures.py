"""The paper's figures (Cheney et al. 2018, figs. 3-6), drawn with matplotlib's Agg backend.

- :func:`plot_fitness_curves`: mean best fitness over generations per treatment, with
  its bootstrap confidence band;
- :func:`plot_waterfall`: the "rainbow waterfall" of one trial, every row as a point at
  (generation, fitness), one stable random colour per morphology, the best-so-far as a
  black line;
- :func:`plot_morphology_grid`: best bodies (rows: generations, columns: trials) as 3-D
  voxels, each body coloured by its fitness; passive tissue is drawn as a paler tint of
  the muscle colour, so that both the fitness and the muscle layout show.

Each function writes one PNG and returns its path. Figures are closed after saving, so
that a long analysis does not accumulate them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402
from matplotlib import colors as mcolors  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

MUSCLE = 2
_MASK64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def morph_colors(morph_id: np.ndarray) -> np.ndarray:
    """A stable random RGB colour per morphology id: the same id gives the same colour
    in every figure and run. [R] int64 -> [R, 3] float in [0, 1].

    The id is mixed with splitmix64 and its bits pick hue, saturation and value.
    """
    with np.errstate(over="ignore"):
        z = np.asarray(morph_id).astype(np.int64).view(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    hue = (z & np.uint64(0xFFFF)).astype(np.float64) / 65536.0
    sat = 0.55 + 0.45 * ((z >> np.uint64(16)) & np.uint64(0xFF)).astype(np.float64) / 255.0
    val = 0.60 + 0.40 * ((z >> np.uint64(24)) & np.uint64(0xFF)).astype(np.float64) / 255.0
    return mcolors.hsv_to_rgb(np.stack([hue, sat, val], axis=-1))


def plot_fitness_curves(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    path: str | Path,
    *,
    ylabel: str = "best fitness (voxel lengths)",
    title: str | None = None,
) -> Path:
    """Mean best fitness over generations, one line and CI band per treatment.

    Args:
        curves: {label: (generations [G], mean [G], ci_generations [C], low [C], high [C])}.
        path: the PNG to write.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for i, (label, (gens, mean, ci_gens, low, high)) in enumerate(curves.items()):
        color = f"C{i % 10}"
        ax.plot(gens, mean, color=color, lw=1.5, label=label)
        ok = np.isfinite(low) & np.isfinite(high)
        if ok.any():
            ax.fill_between(ci_gens[ok], low[ok], high[ok], color=color, alpha=0.25, lw=0)
    ax.set_xlabel("generation")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(frameon=False)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_waterfall(
    generation: np.ndarray,
    fitness: np.ndarray,
    morph_id: np.ndarray,
    path: str | Path,
    *,
    individual: np.ndarray | None = None,
    title: str | None = None,
) -> Path:
    """The rainbow waterfall of one trial.

    Args:
        generation: [R] int, fitness: [R] float, morph_id: [R] int64: every row.
        path: the PNG to write.
        individual: [R] int64 ids. With them each individual is one horizontal line over
            its lifetime (its fitness never changes); without, each row is a point.
    """
    ok = np.isfinite(fitness)
    g, f, m = generation[ok], fitness[ok], morph_id[ok]
    fig, ax = plt.subplots(figsize=(9, 5), dpi=120)
    if individual is not None and len(g):
        ids, first, inverse = np.unique(individual[ok], return_index=True, return_inverse=True)
        last = np.full(len(ids), -1)
        np.maximum.at(last, inverse, g)
        born = g[first]
        segments = np.stack([np.stack([born, f[first]], 1),
                             np.stack([last + 1, f[first]], 1)], 1)  # [I, 2, 2]
        ax.add_collection(LineCollection(segments, colors=morph_colors(m[first]), linewidths=1.0,
                                         rasterized=True))
    else:
        ax.scatter(g, f, c=morph_colors(m), s=2.0, marker="s", linewidths=0, rasterized=True)
    if len(g):
        order = np.argsort(g, kind="stable")
        gens, starts = np.unique(g[order], return_index=True)
        best = np.maximum.accumulate(np.maximum.reduceat(f[order], starts))
        ax.step(np.append(gens, gens[-1] + 1), np.append(best, best[-1]), where="post",
                color="k", lw=0.8, label="best so far")
        ax.legend(frameon=False, loc="lower right")
        ax.autoscale_view()
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness (voxel lengths)")
    if title:
        ax.set_title(title)
    return _save(fig, path)


def plot_morphology_grid(
    materials: Sequence[Sequence[np.ndarray | None]],
    fitness: Sequence[Sequence[float]],
    path: str | Path,
    *,
    row_labels: Sequence[str] = (),
    col_labels: Sequence[Sequence[str]] | None = None,
    title: str | None = None,
    cmap: str = "viridis",
) -> Path:
    """A grid of voxel bodies, each coloured by its fitness on one shared colour scale.

    Args:
        materials: rows of [X, Y, Z] material grids (0 empty, 1 passive, 2 muscle,
            3 hard); ``None`` leaves a cell blank.
        fitness: the same layout of fitness values.
        path: the PNG to write.
        row_labels: one label per row (e.g. "generation 5000").
        col_labels: one label per cell (e.g. "seed 7"), same layout as ``materials``.
    """
    n_rows = len(materials)
    n_cols = max((len(r) for r in materials), default=0)
    if n_rows == 0 or n_cols == 0:
        raise ValueError("plot_morphology_grid: no bodies to draw")
    values = [v for row in fitness for v in row if v is not None and np.isfinite(v)]
    lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
    norm = mcolors.Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)
    colormap = plt.get_cmap(cmap)
    fig = plt.figure(figsize=(1.9 * n_cols + 1.2, 2.0 * n_rows + 0.6), dpi=110)
    for r, row in enumerate(materials):
        for c, mat in enumerate(row):
            if mat is None:
                continue
            ax = fig.add_subplot(n_rows, n_cols, r * n_cols + c + 1, projection="3d")
            fit = fitness[r][c]
            base = np.array(colormap(norm(fit)) if np.isfinite(fit) else (0.6, 0.6, 0.6, 1.0))
            _draw_body(ax, np.asarray(mat), base)
            label = col_labels[r][c] if col_labels is not None else ""
            ax.set_title(f"{label}\n{fit:.2f}" if label else f"{fit:.2f}", fontsize=7)
            if c == 0 and r < len(row_labels):
                ax.text2D(-0.25, 0.5, row_labels[r], transform=ax.transAxes, rotation=90,
                          va="center", fontsize=8)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=colormap)
    fig.colorbar(sm, ax=fig.axes, shrink=0.6, label="fitness (voxel lengths)")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _draw_body(ax, material: np.ndarray, base: np.ndarray) -> None:
    filled = material > 0  # [X, Y, Z]
    colors = np.zeros(material.shape + (4,))
    colors[...] = base
    pale = 0.45 * base + 0.55 * np.array([1.0, 1.0, 1.0, 1.0])
    colors[material != MUSCLE] = pale
    colors[..., 3] = 1.0
    ax.voxels(filled, facecolors=colors, edgecolor=(0, 0, 0, 0.3), linewidth=0.2)
    size = max(material.shape)
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_zlim(0, size)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path
