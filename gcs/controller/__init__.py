"""The controller node: the fixed-rate loop, the flight state machine, safety, wiring.

:class:`ControllerNode` runs one vehicle (:mod:`gcs.controller.node`); its collaborators are
:mod:`~gcs.controller.commands`, :mod:`~gcs.controller.safety`, :mod:`~gcs.controller.port`
and :mod:`~gcs.controller.views`. The loop's own benchmark helpers are in
:mod:`gcs.controller.loop`.
"""

from gcs.controller.flight import FlightLimits as FlightLimits
from gcs.controller.flight import FlightState as FlightState
from gcs.controller.loop import FixedRateLoop as FixedRateLoop
from gcs.controller.loop import LoopStats as LoopStats
from gcs.controller.node import ControllerNode as ControllerNode
from gcs.controller.node import NodeConfig as NodeConfig
