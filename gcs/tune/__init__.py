"""Tuning before flight: identify the vehicle from a log, sweep gains, autotune.

See ``docs/tuning.md``. The math lives in the core (:mod:`gcs.core.identify`,
:mod:`gcs.core.vehicle_model`); this package reads logs and drives the simulator.
"""

from gcs.tune._logdata import flight_data_from_log
from gcs.tune._report import identification_table

__all__ = ["flight_data_from_log", "identification_table"]
