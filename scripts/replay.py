"""Re-simulate a saved champion into a Rerun recording and print its fitness.

    python scripts/replay.py RUN_DIR [trial=S] [generation=G] [treatment=T]
                             [--viewer spawn|web] [--out PATH] [--frames N]

``trial`` defaults to the run's first seed and ``generation`` to the final champion
(``champions/trial-<S>-final.npz``; else ``trial-<S>-gen-<G>.npz``). A run of several
treatments names its champions ``<T>-trial-<S>-...`` and needs ``treatment=T`` (its
labels: ``none``, ``control``, ``morph-t0.2``, ...). The recording goes to
``RUN_DIR/replay-trial-<S>-<tag>.rrd`` unless ``--out`` says otherwise. The printed fitness
is re-simulated with the run's own settings and must equal the recorded one; the script
exits with status 1 when it does not. A diverged robot's fitness (-inf) is printed as
``null``, with ``"diverged": true``, so that the line stays valid JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import torchsoft as ts
from torchsoft.physics.config import recorded_settings
from torchsoft.telemetry import hold_web_viewer, open_streams
from torchsoft.telemetry.layout import MATERIALS, box_eye, gait_eye
from torchsoft.telemetry.voxels import (
    LaneColumns,
    morphology_boxes,
    read_gait,
    send_gait,
    simulate_gaits,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))  # simulate.py beside this script
from simulate import code_note  # noqa: E402


def parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("overrides", nargs="*", help="trial=S generation=G treatment=T")
    p.add_argument("--viewer", choices=["none", "spawn", "web"], default="none")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--device", default=None, help="override the run's device")
    args = p.parse_args(argv)
    args.trial = args.generation = args.treatment = None
    for item in args.overrides:
        key, _, value = item.partition("=")
        if key == "treatment" and value:
            args.treatment = value
            continue
        if key not in ("trial", "generation") or not value.lstrip("-").isdigit():
            p.error(f"{item!r}: expected trial=S, generation=G or treatment=T")
        setattr(args, key, int(value))
    return args


def champion_path(run_dir: Path, trial: int | None, generation: int | None,
                  treatment: str | None = None) -> Path:
    if not (run_dir / "run.json").is_file():
        raise ValueError(f"run_dir: {str(run_dir)!r} has no run.json; is it a torchsoft run?")
    run = json.loads((run_dir / "run.json").read_text())
    seeds = run["seeds"]
    seed = seeds[0] if trial is None else trial
    if seed not in seeds:
        raise ValueError(f"trial={seed}: the run has trials {sorted(set(seeds))}")
    labels = [t["label"] for t in run.get("treatments", [])]
    if len(labels) > 1:
        if treatment not in labels:
            raise ValueError(f"treatment={treatment}: the run holds treatments "
                             f"{', '.join(labels)}; name one")
        stem = f"{treatment}-trial-{seed}"
    else:
        stem = f"trial-{seed}"
    tag = "final" if generation is None else f"gen-{generation:06d}"
    path = run_dir / "champions" / f"{stem}-{tag}.npz"
    if not path.is_file():
        saved = sorted(p.name for p in (run_dir / "champions").glob(f"{stem}-*.npz"))
        raise ValueError(f"generation={generation}: no {path.name}; saved: {', '.join(saved)}")
    return path


def finite_or_none(x: float) -> float | None:
    """JSON has no infinities: a diverged robot's -inf fitness is printed as null."""
    return x if math.isfinite(x) else None


def main(argv: list[str] | None = None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv)
    try:
        path = champion_path(args.run_dir, args.trial, args.generation, args.treatment)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    robot, meta = ts.load_robots_with_metadata(path)
    sim_fields = {f.name for f in dataclasses.fields(ts.SimConfig)}
    sim_meta = {k: tuple(v) if isinstance(v, list) else v
                for k, v in recorded_settings(meta["sim"]).items() if k in sim_fields}
    if args.device is not None:
        sim_meta["device"] = args.device
    sim = ts.SimConfig(**sim_meta)
    res = simulate_gaits(robot, sim, args.frames)
    fitness = float(res.fitness[0])

    out = args.out or args.run_dir / f"replay-{path.stem}.rrd"
    material = robot.material[0].cpu().numpy().astype(np.uint8)
    gait = read_gait(res, 0, robot, sim)
    label = f"fitness {fitness:.2f}"
    lanes = LaneColumns(sim.voxel_size, sim.world)
    lane = lanes.place(gait, label)
    grid = max(material.shape)
    floor = rrb.LineGrid3D(visible=True, spacing=sim.voxel_size)
    layout = rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/gait", name="gait (sim_time)", line_grid=floor,
                              eye_controls=gait_eye(tuple(lanes.extent), grid,
                                                    sim.voxel_size)),
            rrb.Spatial3DView(origin="/morphology", name=f"morphology ({MATERIALS})",
                              line_grid=floor, eye_controls=box_eye(grid, sim.voxel_size)),
            column_shares=[2, 1]),
        rrb.TimePanel(timeline="sim_time", play_state="playing", loop_mode="all",
                      state="collapsed"),
        collapse_panels=True)
    (stream,) = open_streams([out], [f"replay-{path.stem}"], layout, args.viewer)
    centers, half_sizes, colors = morphology_boxes(material, sim.voxel_size)
    stream.log("morphology", rr.Boxes3D(centers=centers, half_sizes=half_sizes, colors=colors,
                                        fill_mode="solid"), static=True)
    stream.log("info", rr.TextDocument(json.dumps(meta, indent=2)), static=True)
    send_gait(stream, "gait", gait, lane, sim.voxel_size, label=label, world=sim.world)
    stream.flush()
    stream.disconnect()

    recorded = float(meta["fitness"])
    print(json.dumps({"champion": str(path), "trial": meta["seed"],
                      "generation": meta["generation"], "id": meta["id"],
                      "fitness": finite_or_none(fitness),
                      "recorded_fitness": finite_or_none(recorded),
                      "diverged": bool(res.diverged[0]),
                      "equal": fitness == recorded, "recording": str(out)}, allow_nan=False))
    if fitness != recorded:
        print(f"error: replayed fitness {fitness!r} != recorded {recorded!r}", file=sys.stderr)
        if (note := code_note(meta, sim, "replay")) is not None:
            print(note, file=sys.stderr)
        return 1
    hold_web_viewer()
    return 0


if __name__ == "__main__":
    sys.exit(main())
