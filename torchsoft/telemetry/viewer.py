"""Opening recordings: always to a file, and optionally to a live viewer (``log.viewer``).

* ``none``: headless, the ``.rrd`` file only (the default);
* ``spawn``: also stream to a desktop viewer started here (``rerun`` on the PATH);
* ``web``: also serve the recordings over gRPC and the web viewer on localhost, and log
  the URL to open.
"""

from __future__ import annotations

import logging
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

log = logging.getLogger("torchsoft.telemetry")

VIEWERS = ("none", "spawn", "web")
GRPC_PORT = 9876
WEB_PORT = 9090


def check_viewer(viewer: str) -> str:
    if viewer not in VIEWERS:
        raise ValueError(f"log.viewer: must be one of {', '.join(VIEWERS)}, got {viewer!r}")
    return viewer


def open_streams(paths: list[Path], recording_ids: list[str], blueprint: rrb.Blueprint,
                 viewer: str = "none") -> list[rr.RecordingStream]:
    """One stream per path, each saved there with ``blueprint`` as its default.

    Args:
        paths: [T] ``.rrd`` files to write.
        recording_ids: [T] stable ids (the same seed gives the same recording).
        blueprint: the stored layout.
        viewer: 'none', 'spawn' or 'web'.
    """
    check_viewer(viewer)
    streams = []
    url = f"rerun+http://127.0.0.1:{GRPC_PORT}/proxy"
    if viewer == "spawn":
        rr.spawn(port=GRPC_PORT, connect=False)
    for k, (path, rid) in enumerate(zip(paths, recording_ids, strict=True)):
        # Headless files are chunked only where we flush, never by the SDK's 200 ms tick,
        # so two runs of one seed write the same chunks (`rerun rrd compare` passes).
        batching = rr.ChunkBatcherConfig.NEVER() if viewer == "none" else None
        stream = rr.RecordingStream("torchsoft", recording_id=rid, batcher_config=batching)
        path.parent.mkdir(parents=True, exist_ok=True)
        if viewer == "none":
            stream.save(path, default_blueprint=blueprint)
        else:
            # The first web stream hosts the gRPC server; every other stream sends to it.
            live = (rr.GrpcServerSink(bind_ip="127.0.0.1", port=GRPC_PORT)
                    if viewer == "web" and k == 0 else rr.GrpcSink(url))
            stream.set_sinks(rr.FileSink(path), live, default_blueprint=blueprint)
        streams.append(stream)
    if viewer == "web":
        rr.serve_web_viewer(web_port=WEB_PORT, open_browser=False, connect_to=url)
        link = f"http://localhost:{WEB_PORT}/?url={url}"
        log.info("rerun web viewer: %s", link)
        print(f"rerun web viewer: {link}", flush=True)
    return streams
