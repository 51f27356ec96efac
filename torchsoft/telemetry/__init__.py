"""Run telemetry: the Parquet history, Rerun recordings and progress reports."""

from torchsoft.telemetry.history import SCHEMA, HistoryWriter
from torchsoft.telemetry.progress import Progress
from torchsoft.telemetry.recording import FitnessRecordings

__all__ = ["SCHEMA", "FitnessRecordings", "HistoryWriter", "Progress"]
