"""Reference trajectories: analytic generators, waypoint splines, feasibility checks.

A trajectory maps time in s to reference rows laid out as in :mod:`gcs.core.layout`
(position, velocity, acceleration, yaw, yaw rate, yaw acceleration; world frame, z up).
Everything here is pure: waypoint text is parsed from and formatted to ``str``.
"""

from ._analytic import Circle as Circle
from ._analytic import Fig7Tour as Fig7Tour
from ._analytic import Figure8 as Figure8
from ._analytic import Helix as Helix
from ._analytic import Hover as Hover
from ._analytic import Step as Step
from ._base import Trajectory as Trajectory
from ._base import TrajectoryBase as TrajectoryBase
from ._base import sample_at as sample_at
from ._feasibility import LIMITS as LIMITS
from ._feasibility import Limit as Limit
from ._feasibility import SegmentedTrajectory as SegmentedTrajectory
from ._feasibility import Violation as Violation
from ._feasibility import check_feasibility as check_feasibility
from ._ident import IDENT_FREQUENCIES_HZ as IDENT_FREQUENCIES_HZ
from ._ident import Identification as Identification
from ._registry import GENERATORS as GENERATORS
from ._registry import make_trajectory as make_trajectory
from ._spline import MIN_SEGMENT_TIME_S as MIN_SEGMENT_TIME_S
from ._spline import WaypointSpline as WaypointSpline
from ._transition import Transition as Transition
from ._transition import quintic_coefficients as quintic_coefficients
from ._waypoints import FORMATS as FORMATS
from ._waypoints import Format as Format
from ._waypoints import format_waypoints as format_waypoints
from ._waypoints import parse_waypoints as parse_waypoints
