"""Run telemetry: the Parquet history, Rerun recordings and progress reports."""

from torchsoft.telemetry.history import SCHEMA, HistoryWriter
from torchsoft.telemetry.layout import blueprint
from torchsoft.telemetry.progress import Progress
from torchsoft.telemetry.recording import RecordingSettings, TrialRecordings
from torchsoft.telemetry.viewer import VIEWERS, check_viewer, hold_web_viewer, open_streams

__all__ = ["SCHEMA", "VIEWERS", "HistoryWriter", "Progress", "RecordingSettings",
           "TrialRecordings", "blueprint", "check_viewer", "hold_web_viewer", "open_streams"]
