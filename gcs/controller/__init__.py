"""The controller node: the fixed-rate loop, the flight state machine, safety, wiring."""

from gcs.controller.loop import DEFAULT_SPIN_S as DEFAULT_SPIN_S
from gcs.controller.loop import FixedRateLoop as FixedRateLoop
from gcs.controller.loop import LoopStats as LoopStats
from gcs.controller.loop import Percentiles as Percentiles
from gcs.controller.loop import compare_spin as compare_spin
from gcs.controller.loop import measure as measure
