"""A PD position controller in a dozen lines (a controller plugin).

Try it:  gcs sim circle --controller pd --set kp=6 --set kd=4
Compare: gcs sim circle --controller smc
It asks for an acceleration from the position and velocity errors, then reuses the core's
thrust (eq 15) and attitude inversion (eqs 17–20) to turn that into a command.
"""

from __future__ import annotations

import numpy as np

from gcs.core.smc import attitude_from_acceleration, thrust_from_acceleration


class PD:
    """q̈ = q̈d − kp·(q − qd) − kd·(q̇ − q̇d) on x, y, z, and PD on yaw."""

    def __init__(self, *, kp: float = 4.0, kd: float = 3.0, kp_z: float = 36.0, kd_z: float = 12.0,
                 vehicle=None) -> None:  # fmt: skip
        self.kp, self.kd, self.kp_z, self.kd_z = kp, kd, kp_z, kd_z
        # The runner passes Table I's vehicle to a constructor that asks for one.
        self.mass, self.g, self.Iz = vehicle.mass, vehicle.gravity, vehicle.Iz

    def step(self, est: np.ndarray, ref: np.ndarray) -> np.ndarray:
        e, de = est[0:3] - ref[0:3], est[3:6] - ref[3:6]  # position and velocity errors
        acc = ref[6:9] - np.array([self.kp, self.kp, self.kp_z]) * e
        acc -= np.array([self.kd, self.kd, self.kd_z]) * de
        # Limits as the built-ins: thrust in [0.1, 2.5]·m·g, each angle within ±30°.
        u1 = thrust_from_acceleration(acc[2], est[6], est[7], self.mass, self.g, 0.1, 2.5)
        phi_d, theta_d = attitude_from_acceleration(acc[0], acc[1], u1, est[8], self.mass, 0.5236)
        e_psi = (est[8] - ref[9] + np.pi) % (2 * np.pi) - np.pi  # yaw error, wrapped
        yaw_rate = ref[10] - 2.0 * e_psi  # for an autopilot that takes a yaw rate
        yaw_torque = self.Iz * (ref[11] - 16.0 * e_psi - 8.0 * (est[11] - ref[10]))
        # The command: φd, θd (rad), yaw rate (rad/s), thrust u1 (N), yaw torque u4 (N·m).
        return np.array([phi_d, theta_d, yaw_rate, u1, yaw_torque])


CONTROLLERS = {"pd": PD}
