"""The browser ground station (``gcs ui``): a viser app that talks only to the Zenoh bus.

Modules: :mod:`~gcs.ui.app` wires the server, the bus client and the panels;
:mod:`~gcs.ui.scene` draws the 3D view; :mod:`~gcs.ui.editor` edits trajectories;
:mod:`~gcs.ui.gains` tunes gains; :mod:`~gcs.ui.panels` holds status, commands and RMSE;
:mod:`~gcs.ui.plots` the live plots. The pure parts (the editor's plan, the RMSE tracker,
the telemetry ring) live in private modules with their own tests.
"""

from gcs.ui.app import GroundStation as GroundStation
from gcs.ui.app import PortBusy as PortBusy
from gcs.ui.app import UiConfig as UiConfig
