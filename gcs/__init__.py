"""smc-gcs: a ground-control station for sliding-mode quadrotor trajectory following.

The package is layered (imports point downward): :mod:`gcs.core` holds the paper's
models, controllers, trajectories and metrics with no I/O; :mod:`gcs.sim` runs them;
the command line lives in :mod:`gcs.cli`.
"""

__version__ = "0.1.0"
