"""The paper's figures (Cheney et al. 2018, figs. 3-6), drawn with matplotlib's Agg backend.

- :func:`plot_fitness_curves`: mean best fitness over generations per treatment, with
  its bootstrap confidence band;
- :func:`plot_waterfall`: the "rainbow waterfall" of one trial, every row as a point at
  (generation, fitness), one stable random colour per morphology, the best-so-far as a
  black line;
- :func:`plot_morphology_grid`: best bodies (rows: generations, columns: trials) as 3-D
  voxels in the material palette of the viewer (:mod:`torchsoft.palette`:
  red muscle, cyan passive, grey hard), each framed in a colour of its fitness on one
  shared scale and captioned with it.

Axes end at the last generation, and legends sit outside the data.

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
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from torchsoft import palette  # noqa: E402


def morph_colors(morph_id: np.ndarray) -> np.ndarray:
    """[R, 3] float RGB in [0, 1]: the viewer's stable colour per morphology id
    (:func:`torchsoft.palette.morph_colors`), so figures and recordings agree."""
    return palette.morph_colors(morph_id).astype(np.float64) / 255.0


def plot_fitness_curves(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    path: str | Path,
    *,
    ylabel: str = "best fitness (voxel lengths)",
    title: str | None = None,
    references: Mapping[str, Sequence[tuple[int, float]]] | None = None,
) -> Path:
    """Mean best fitness over generations, one line and CI band per treatment.

    Args:
        curves: {label: (generations [G], mean [G], ci_generations [C], low [C], high [C])}.
        path: the PNG to write.
        references: {label: [(generation, value), ...]}: published points drawn as open
            diamonds in the colour of the curve of that label (those past the curves'
            last generation are left out).
    """
    fig, ax = plt.subplots(figsize=(8, 5), dpi=130)
    last = 0
    for i, (label, (gens, mean, ci_gens, low, high)) in enumerate(curves.items()):
        if len(gens):
            last = max(last, int(np.max(gens)))
        color = f"C{i % 10}"
        ax.plot(gens, mean, color=color, lw=1.5, label=label)
        ok = np.isfinite(low) & np.isfinite(high)
        if ok.any():
            ax.fill_between(ci_gens[ok], low[ok], high[ok], color=color, alpha=0.25, lw=0)
    for i, label in enumerate(curves):
        points = [(g, v) for g, v in (references or {}).get(label, ()) if g <= last]
        if points:
            g, v = zip(*points, strict=True)
            ax.plot(g, v, linestyle="none", marker="D", mfc="none", mec=f"C{i % 10}", ms=8,
                    mew=1.5, label=f"{label}: paper", clip_on=False, zorder=5)
    ax.set_xlim(0, max(last, 1))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel(ylabel)
    entries = len(ax.get_legend_handles_labels()[1])
    ncol = min(max(entries, 1), 4 if entries <= 4 else 3)
    rows = -(-entries // ncol)
    if title:
        ax.set_title(title, pad=12 + 16 * rows)  # above the legend's rows
    ax.legend(frameon=False, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=ncol,
              borderaxespad=0.2)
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
    fig, ax = plt.subplots(figsize=(10, 5.5), dpi=130)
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
        ax.legend(frameon=False, loc="lower right", bbox_to_anchor=(1.0, 1.0),
                  borderaxespad=0.2)
        ax.autoscale_view()
        ax.set_xlim(gens[0], max(gens[-1], gens[0] + 1))
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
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
    """A grid of voxel bodies in their materials, each framed and captioned by fitness.

    Args:
        materials: rows of [X, Y, Z] material grids (0 empty, 1 passive, 2 muscle,
            3 hard); ``None`` leaves a cell blank.
        fitness: the same layout of fitness values.
        path: the PNG to write.
        row_labels: one label per row (e.g. "generation 5000").
        col_labels: one label per cell (e.g. "seed 7"), same layout as ``materials``.
        cmap: the colour map of the frames (fitness on one scale for the whole grid).
    """
    n_rows = len(materials)
    n_cols = max((len(r) for r in materials), default=0)
    if n_rows == 0 or n_cols == 0:
        raise ValueError("plot_morphology_grid: no bodies to draw")
    values = [v for row in fitness for v in row if v is not None and np.isfinite(v)]
    lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
    norm = mcolors.Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)
    colormap = plt.get_cmap(cmap)
    cell = 2.6  # inches per body
    fig = plt.figure(figsize=(cell * n_cols + 1.6, cell * 1.1 * n_rows + 1.2), dpi=110)
    grid = fig.add_gridspec(n_rows, n_cols, left=0.06, right=0.9, bottom=0.1, top=0.88,
                            wspace=0.08, hspace=0.25)
    for r, row in enumerate(materials):
        for c, mat in enumerate(row):
            if mat is None:
                continue
            ax = fig.add_subplot(grid[r, c], projection="3d")
            fit = fitness[r][c]
            frame = colormap(norm(fit)) if np.isfinite(fit) else (0.6, 0.6, 0.6, 1.0)
            _draw_body(ax, np.asarray(mat))
            _frame(fig, ax, frame)
            label = col_labels[r][c] if col_labels is not None else ""
            caption = f"fitness {fit:.2f}" if np.isfinite(fit) else "fitness n/a"
            ax.set_title(f"{label}\n{caption}" if label else caption, fontsize=9, pad=0)
            if c == 0 and r < len(row_labels):
                ax.text2D(-0.12, 0.5, row_labels[r], transform=ax.transAxes, rotation=90,
                          va="center", ha="center", fontsize=10)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=colormap)
    bar = fig.add_axes((0.92, 0.25, 0.015, 0.5))
    fig.colorbar(sm, cax=bar, label="fitness (frame colour, voxel lengths)")
    fig.legend(handles=[Patch(facecolor=rgb, edgecolor="k", linewidth=0.3, label=name)
                        for name, rgb in palette.material_legend()],
               loc="lower center", ncol=3, frameon=False, fontsize=9,
               bbox_to_anchor=(0.48, 0.0))
    if title:
        fig.suptitle(title, fontsize=12)
    return _save(fig, path)


def _frame(fig, ax, color) -> None:
    """A coloured rectangle around a 3-D axes' cell."""
    box = ax.get_position()
    fig.add_artist(plt.Rectangle((box.x0, box.y0), box.width, box.height, fill=False,
                                 edgecolor=color, linewidth=3.0, transform=fig.transFigure))


def _draw_body(ax, material: np.ndarray) -> None:
    filled = material > 0  # [X, Y, Z]
    colors = np.zeros(material.shape + (4,))
    colors[..., :3] = palette.material_colors(material).astype(np.float64) / 255.0
    colors[..., 3] = 1.0
    ax.voxels(filled, facecolors=colors, edgecolor=(0, 0, 0, 0.35), linewidth=0.3)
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
