"""Motion-capture sources for a real (or emulated) vehicle, and the gate they pass through.

Interface: a source delivers poses (x, y, z, φ, θ, ψ in the project's ENU z-up frame, with
the source's own timestamp) into a :class:`~gcs.mocap.gating.PoseSlot`; the controller's
loop takes the newest one each tick, never waiting. Every pose passes a
:class:`~gcs.mocap.gating.PoseGate` first (non-finite values, out-of-order stamps,
implausible jumps and speeds are refused and counted), and the slot reports the age of the
last accepted pose, which drives the mocap-stale failsafe.

Sources: :mod:`gcs.mocap.zenoh` (``gcs/ID/mocap``, from any bridge: Vicon, OptiTrack,
Qualisys …) and the vehicle's own LOCAL_POSITION_NED / ODOMETRY / ATTITUDE, read by
:mod:`gcs.vehicles.mavlink`. The simulated mocap lives with the sim plant
(:mod:`gcs.sim.mocap`).
"""
