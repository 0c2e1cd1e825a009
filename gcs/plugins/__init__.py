"""Plugins: trajectories, controllers and plants (plant options: forces such as gusts)
that a student writes without editing the core.

A plugin is a class whose constructor's keyword arguments (a dataclass's fields) are its
parameters; the UI builds inputs for them and ``--set NAME=VALUE`` sets them. It is found
as an installed package's entry point (groups ``smc_gcs.trajectories``,
``smc_gcs.controllers``, ``smc_gcs.plants``) or in a file of a plugins folder (``plugins/``
of the checkout, ``--plugins DIR``) that maps names to classes in ``TRAJECTORIES``,
``CONTROLLERS`` or ``PLANTS``. See docs/plugins.md.
"""

from gcs.plugins._guard import GuardedController as GuardedController
from gcs.plugins._guard import GuardedPlantOption as GuardedPlantOption
from gcs.plugins._guard import GuardedTrajectory as GuardedTrajectory
from gcs.plugins._guard import PluginFault as PluginFault
from gcs.plugins._params import Param as Param
from gcs.plugins._params import parameters_of as parameters_of
from gcs.plugins._params import parse_value as parse_value
from gcs.plugins._registry import GROUPS as GROUPS
from gcs.plugins._registry import KINDS as KINDS
from gcs.plugins._registry import TABLES as TABLES
from gcs.plugins._registry import Plugin as Plugin
from gcs.plugins._registry import Registry as Registry
from gcs.plugins._registry import checkout_plugin_dir as checkout_plugin_dir
from gcs.plugins._registry import discover as discover
from gcs.plugins._sim import PluginChoice as PluginChoice
from gcs.plugins._sim import simulate_with_plugins as simulate_with_plugins
from gcs.plugins._sim import split_assignments as split_assignments
