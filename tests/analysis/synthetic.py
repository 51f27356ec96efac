"""Synthetic run directories for the analysis tests and the paper-scale measurement.

Two kinds:

- :func:`write_history` writes hand-made rows (known answers) as ``history.parquet``;
- :func:`simulate_history` runs a cheap stand-in for evolution, vectorised over trials
  (children of uniformly drawn parents, body or control mutation, truncation on a
  fitness-and-age score), and streams its rows to Parquet row groups. Its numbers mean
  nothing; it only has the shape of real histories (ids, parents, new morphologies,
  ages, births and deaths), at any scale.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

MUTATIONS = ("init", "body", "control")
SCHEMA = pa.schema([
    ("trial", pa.int64()),
    ("generation", pa.int32()),
    ("id", pa.int64()),
    ("parent_id", pa.int64()),
    ("morph_id", pa.int64()),
    ("mutation", pa.dictionary(pa.int8(), pa.string())),
    ("voxels_changed", pa.int32()),
    ("age", pa.int32()),
    ("fitness", pa.float64()),
    ("diverged", pa.bool_()),
    ("survived", pa.bool_()),
])


def write_run_json(run_dir: Path, protection: str, seeds, threshold=0.0, resolution=5) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "run.json").write_text(json.dumps({
        "protection": protection, "threshold": threshold, "resolution": resolution,
        "seeds": [int(s) for s in seeds],
    }))


def write_history(path: Path, rows: list[dict], *, parts: int = 1) -> Path:
    """Write hand-made rows (dicts with at least trial, generation, id, parent_id,
    morph_id, mutation, age, fitness) as a file, or as ``parts`` part files in a
    directory named ``history.parquet``."""
    cols = {name: [r[name] if name in r else _default(name, r) for r in rows]
            for name in SCHEMA.names}
    table = pa.table({
        name: pa.array(values, type=pa.string() if name == "mutation" else SCHEMA.field(name).type)
        for name, values in cols.items()
    })
    if parts == 1:
        pq.write_table(table, path, row_group_size=max(1, len(rows) // 3))
    else:
        path.mkdir(parents=True, exist_ok=True)
        for i, idx in enumerate(np.array_split(np.arange(len(rows)), parts)):
            pq.write_table(table.take(pa.array(idx[::-1])), path / f"part-{i}.parquet")
    return path


def _default(name: str, row: dict):
    return {"voxels_changed": 0, "diverged": row.get("fitness", 0.0) == -np.inf,
            "survived": True}[name]


def simulate_history(
    path: Path,
    *,
    seeds=(1, 2, 3),
    generations: int = 30,
    population: int = 25,
    protection: str = "morph",
    rng_seed: int = 0,
    flush_every: int = 200,
    diverge_rate: float = 1e-3,
    fitness_step: float | None = None,
) -> dict[int, list[tuple[int, int, float]]]:
    """Stream a stand-in evolution of ``len(seeds)`` trials to ``path`` (one file,
    a row group every ``flush_every`` generations; 2 * population rows per trial and
    generation). A child diverges (-inf) with probability ``diverge_rate``; a
    ``fitness_step`` rounds fitness to its multiples, so that ties are common.

    Returns:
        {seed: [(generation, morph_id, fitness) of the best-so-far, when it changes]}, to
        write champions from; morphologies are drawn as ``morph_id``-seeded grids by
        :func:`champion_material`.
    """
    rng = np.random.default_rng(rng_seed)
    t, p = len(seeds), population
    trial = np.repeat(np.asarray(seeds, dtype=np.int64), 2 * p).reshape(t, 2 * p)
    ids = np.tile(np.arange(p, dtype=np.int64), (t, 1))  # [T, P]
    parent = np.full((t, p), -1, dtype=np.int64)
    morph = rng.integers(0, 2**62, size=(t, p))
    mut = np.zeros((t, p), dtype=np.int8)
    age = np.zeros((t, p), dtype=np.int32)
    fit = rng.random((t, p))
    if fitness_step is not None:
        fit = np.round(fit / fitness_step) * fitness_step
    next_id = p
    champions = {int(s): [] for s in seeds}
    best_so_far = np.full(t, -np.inf)
    writer = pq.ParquetWriter(path, SCHEMA)
    chunk: list[dict[str, np.ndarray]] = []
    rows_t = np.arange(t)[:, None]
    for g in range(generations):
        pick = rng.integers(0, p, size=(t, p))  # [T, C] parent of each child
        body = rng.random((t, p)) < 0.5
        c_ids = next_id + np.arange(p, dtype=np.int64)[None, :].repeat(t, 0)
        next_id += p
        c_parent = np.take_along_axis(ids, pick, 1)
        c_morph = np.where(body, rng.integers(0, 2**62, size=(t, p)),
                           np.take_along_axis(morph, pick, 1))
        p_fit = np.take_along_axis(fit, pick, 1)
        c_fit = p_fit + np.where(body, rng.normal(-0.5, 0.5, (t, p)), rng.normal(0.02, 0.1, (t, p)))
        if fitness_step is not None:
            c_fit = np.round(c_fit / fitness_step) * fitness_step
        c_fit[rng.random((t, p)) < diverge_rate] = -np.inf
        c_age = np.where(body, 0, np.take_along_axis(age, pick, 1)).astype(np.int32)
        all_ids = np.concatenate([ids, c_ids], 1)  # [T, 2P]
        all_parent = np.concatenate([parent, c_parent], 1)
        all_morph = np.concatenate([morph, c_morph], 1)
        all_mut = np.concatenate([mut, np.where(body, 1, 2).astype(np.int8)], 1)
        all_age = np.concatenate([age, c_age], 1)
        all_fit = np.concatenate([fit, c_fit], 1)
        bonus = 0.5 / (1.0 + all_age) if protection == "morph" else 0.0
        score = np.where(np.isfinite(all_fit), all_fit + bonus, -np.inf)
        keep = np.argsort(-score, axis=1, kind="stable")[:, :p]  # [T, P]
        survived = np.zeros((t, 2 * p), dtype=bool)
        survived[rows_t, keep] = True
        chunk.append({
            "trial": trial, "generation": np.full((t, 2 * p), g, dtype=np.int32),
            "id": all_ids, "parent_id": all_parent, "morph_id": all_morph,
            "mutation": all_mut, "voxels_changed": np.where(all_mut == 1, 3, 0).astype(np.int32),
            "age": all_age, "fitness": all_fit, "diverged": ~np.isfinite(all_fit),
            "survived": survived,
        })
        gen_best = all_fit.argmax(1)
        for i in np.flatnonzero(all_fit[np.arange(t), gen_best] > best_so_far):
            best_so_far[i] = all_fit[i, gen_best[i]]
            champions[int(seeds[i])].append((g, int(all_morph[i, gen_best[i]]), best_so_far[i]))
        ids, parent, morph = (np.take_along_axis(a, keep, 1) for a in (all_ids, all_parent,
                                                                       all_morph))
        mut, fit = np.take_along_axis(all_mut, keep, 1), np.take_along_axis(all_fit, keep, 1)
        age = np.take_along_axis(all_age, keep, 1) + 1
        if len(chunk) == flush_every or g == generations - 1:
            writer.write_table(_to_table(chunk))
            chunk = []
    writer.close()
    return champions


def _to_table(chunk: list[dict[str, np.ndarray]]) -> pa.Table:
    cols = {}
    for name in SCHEMA.names:
        values = np.concatenate([c[name].ravel() for c in chunk])
        if name == "mutation":
            cols[name] = pa.DictionaryArray.from_arrays(pa.array(values), pa.array(MUTATIONS))
        else:
            cols[name] = pa.array(values, type=SCHEMA.field(name).type)
    return pa.table(cols, schema=SCHEMA)


def champion_material(morph_id: int, resolution: int = 4) -> np.ndarray:
    """A deterministic, viable-looking voxel grid for a morphology id: [R, R, R] uint8."""
    rng = np.random.default_rng(morph_id % (2**32))
    mat = rng.integers(0, 3, size=(resolution,) * 3).astype(np.uint8)
    mat[0, 0, 0] = 2
    return mat


def write_champions(run_dir: Path, champions: dict[int, list[tuple[int, int, float]]],
                    resolution: int = 4) -> list[Path]:
    """Write each best-so-far change with ``ts.save_robots`` as
    ``champions/trial<seed>_gen<g>.npz``, metadata {trial, generation, fitness, morph_id}."""
    import torch

    import torchsoft as ts

    out = []
    for seed, changes in champions.items():
        for g, morph_id, fitness in changes:
            mat = torch.from_numpy(champion_material(morph_id, resolution)[None].astype(np.int64))
            robots = ts.Robots(material=mat, phase=torch.zeros(mat.shape),
                               frequency=torch.full((1,), 7.5))
            path = run_dir / "champions" / f"trial{seed}_gen{g:06d}.npz"
            ts.save_robots(path, robots, metadata={"trial": seed, "generation": g,
                                                   "fitness": fitness, "morph_id": morph_id})
            out.append(path)
    return out
