"""The pure core: Table I, the paper's models, the controllers, trajectories, metrics.

Nothing here performs I/O. Kernels are compiled with numba and exchange float64 arrays
laid out as in :mod:`gcs.core.layout`.
"""

from gcs.core.controller import CONTROLLER_KINDS as CONTROLLER_KINDS
from gcs.core.controller import Controller as Controller
from gcs.core.controller import KernelController as KernelController
from gcs.core.estimator import MocapNoise as MocapNoise
from gcs.core.params import FullModelParams as FullModelParams
from gcs.core.params import VehicleParams as VehicleParams
from gcs.core.pid import PidGains as PidGains
from gcs.core.smc import SlidingModeGains as SlidingModeGains
from gcs.core.smc import SmcOptions as SmcOptions
