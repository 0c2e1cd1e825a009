"""Column layouts of the float64 vectors that flow between the core's kernels.

The kernels are compiled (numba) and exchange flat ``float64`` arrays rather than
objects, so that one tick allocates nothing. These constants name each column;
use them instead of bare numbers.

State (truth or estimate), 12 values, world frame ENU z-up, SI units::

    x, y, z [m]  vx, vy, vz [m/s]  phi, theta, psi [rad]  phi_dot, theta_dot, psi_dot [rad/s]

The angles are ZYX Euler angles, R = Rz(psi) Ry(theta) Rx(phi) (paper eq 3), and the
rates are Euler-angle rates, as in the paper's eq 11.

Reference (a trajectory sample), 12 values::

    x_d, y_d, z_d [m]  vx_d, vy_d, vz_d [m/s]  ax_d, ay_d, az_d [m/s^2]
    psi_d [rad]  psi_dot_d [rad/s]  psi_ddot_d [rad/s^2]

Command (what a controller sends to the attitude autopilot), 5 values::

    phi_d, theta_d [rad]  yaw_rate_d [rad/s]  thrust u1 [N]  yaw_torque u4 [N m]

The Hummingbird's autopilot takes a yaw *rate*; the paper's simulation instead drives
the yaw row of eq 11 with the torque u4 of eq 16. Every controller fills both, and the
plant's ``yaw_input`` option says which one it reads.
"""

from __future__ import annotations

from typing import Final

# State
X: Final = 0
Y: Final = 1
Z: Final = 2
VX: Final = 3
VY: Final = 4
VZ: Final = 5
PHI: Final = 6
THETA: Final = 7
PSI: Final = 8
PHI_DOT: Final = 9
THETA_DOT: Final = 10
PSI_DOT: Final = 11
STATE_SIZE: Final = 12
# What motion capture measures (x, y, z, φ, θ, ψ) and the rates of those same quantities.
POSE_COLUMNS: Final = (X, Y, Z, PHI, THETA, PSI)
RATE_COLUMNS: Final = (VX, VY, VZ, PHI_DOT, THETA_DOT, PSI_DOT)

# Reference
REF_POS: Final = slice(0, 3)
REF_VEL: Final = slice(3, 6)
REF_ACC: Final = slice(6, 9)
REF_PSI: Final = 9
REF_PSI_DOT: Final = 10
REF_PSI_DDOT: Final = 11
REF_SIZE: Final = 12

# Command
CMD_PHI: Final = 0
CMD_THETA: Final = 1
CMD_YAW_RATE: Final = 2
CMD_THRUST: Final = 3
CMD_YAW_TORQUE: Final = 4
CMD_SIZE: Final = 5

# Diagnostics: per axis (x, y, z, psi) the sliding variable s, sat(s) = s/(|s|+eps),
# the equivalent part and the switching part of the axis' acceleration demand, then a
# flag set to 1.0 when the non-finite guard replaced the command.
DIAG_S: Final = slice(0, 4)
DIAG_SAT: Final = slice(4, 8)
DIAG_EQUIVALENT: Final = slice(8, 12)
DIAG_SWITCHING: Final = slice(12, 16)
DIAG_GUARD: Final = 16
DIAG_SIZE: Final = 17

AXES: Final = ("x", "y", "z", "psi")
