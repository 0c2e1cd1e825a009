"""Flight logs: MCAP recording in the controller, reading, summaries, CSV, and replay.

See ``docs/logs.md``.
"""

from gcs.logs._analysis import (
    export_csv,
    format_list,
    format_summary,
    list_logs,
    live_rmse_at_statuses,
    summarize,
)
from gcs.logs._calibrate import HoverFit, calibrate_hover, format_hover_fit
from gcs.logs._reader import FlightLog, LogError, LogMessage, read_log
from gcs.logs._recorder import DEFAULT_LOG_DIR_ENV, FlightRecorder, default_log_dir
from gcs.logs._schemas import (
    CHANNELS,
    CommandRecord,
    MocapRecord,
    VehicleRecord,
    json_schema,
)

__all__ = [
    "CHANNELS",
    "DEFAULT_LOG_DIR_ENV",
    "CommandRecord",
    "FlightLog",
    "FlightRecorder",
    "HoverFit",
    "LogError",
    "LogMessage",
    "MocapRecord",
    "VehicleRecord",
    "calibrate_hover",
    "default_log_dir",
    "export_csv",
    "format_hover_fit",
    "format_list",
    "format_summary",
    "json_schema",
    "list_logs",
    "live_rmse_at_statuses",
    "read_log",
    "summarize",
]
