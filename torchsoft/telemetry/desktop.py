"""Opening finished recordings in Rerun's desktop viewer, paused at their last generation.

A recording's stored blueprint cannot place the time cursor (Rerun 0.41's time panel has
a play state but no time), so ``rerun trial-1.rrd`` opens following the newest data:
at the last generation, but playing. :func:`open_paused` drives a viewer through Rerun's
viewer-control API (``rerun.experimental.ViewerClient``) instead: it opens the files,
waits until they have loaded, and pauses each recording with a ``generation`` timeline at
its last generation. Recordings without one (a replayed champion's gait, on ``sim_time``)
are left as their blueprint opens them. ``scripts/view.py`` is the command-line front.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path

from rerun.experimental import ViewerClient

TIMELINE = "generation"


def recording_files(paths: Iterable[str | Path]) -> list[Path]:
    """The ``.rrd`` files named, a run directory standing for the recordings in it (its
    trials' first, then ``treatments.rrd``, then replays). Raises ValueError naming a path
    that does not exist, is not a ``.rrd`` file, or is a directory without recordings."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.rrd"), key=lambda f: (_order(f.name), f.name))
            if not found:
                raise ValueError(f"{p}: a directory with no .rrd recordings in it")
            out += found
        elif p.is_file():
            if p.suffix != ".rrd":
                raise ValueError(f"{p}: not a Rerun recording (expected a .rrd file or a "
                                 "run directory)")
            out.append(p)
        else:
            raise ValueError(f"{p}: no such file or directory")
    if not out:
        raise ValueError("no recordings given")
    return out


def _order(name: str) -> int:
    if name.startswith("replay-"):
        return 2
    return 1 if name == "treatments.rrd" else 0


def open_paused(client: ViewerClient, files: list[Path], *, timeout: float = 60.0
                ) -> dict[str, int]:
    """Open ``files`` in the viewer ``client`` drives and pause each recording that has a
    ``generation`` timeline at its last generation; the first file's recording is shown.

    Returns {store id: generation} for the recordings paused. Raises TimeoutError when the
    viewer is still loading after ``timeout`` seconds.
    """
    opened: list[str] = []
    for f in files:
        opened += client.open(str(Path(f).resolve())).store_ids
    end = time.monotonic() + timeout
    while True:
        state = client.get_state()
        ready = {r.store_id: r for r in state.recordings if r.store_id in opened}
        if not state.loading and all(s in ready and ready[s].timelines for s in opened):
            break
        if time.monotonic() > end:
            raise TimeoutError(f"the viewer was still loading {len(opened)} recording(s) "
                               f"after {timeout:.0f} s")
        time.sleep(0.2)
    paused = {}
    for store_id in opened:
        last = next((t.end for t in ready[store_id].timelines
                     if t.name == TIMELINE and t.end is not None), None)
        if last is None:
            continue
        client.set_time(TIMELINE, sequence=int(last), play_state="paused", recording=store_id)
        paused[store_id] = int(last)
    if opened:  # show the first file's recording, and wait until the viewer does
        client.set_location(ready[opened[0]].location)
        while client.get_state().active_recording != opened[0]:
            if time.monotonic() > end:
                raise TimeoutError(f"the viewer did not switch to {files[0]} within "
                                   f"{timeout:.0f} s")
            time.sleep(0.1)
    return paused
