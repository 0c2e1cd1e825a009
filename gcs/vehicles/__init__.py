"""Vehicles behind one interface: the sim plant, or a MAVLink autopilot.

The controller node (:mod:`gcs.controller.node`) drives whichever plant is live. The sim
plant is :class:`gcs.sim.plant.SimPlant` with its simulated mocap; the MAVLink plant is
:class:`~gcs.vehicles.hardware.HardwarePlant`, which offers the node the same three things
per tick:

* ``sample() -> (pose, new)``: the newest accepted mocap pose (x, y, z, φ, θ, ψ, ENU z-up),
  never waiting;
* ``send(command, motors_on=, psi=, dt=)``: this tick's command (layout CMD) onto the wire;
* ``events()``: what the link has to report (acks, status texts, faults), as events.

Modules: :mod:`~gcs.vehicles.mavlink` (the link: heartbeat, parameters, arming and mode,
the SET_ATTITUDE_TARGET stream, the receiver), :mod:`~gcs.vehicles._frames` (the thrust
map and the attitude target; the ENU↔NED/FRD math itself is :mod:`gcs.core.frames`),
:mod:`~gcs.vehicles.failsafe` (the controller's failsafe states),
:mod:`~gcs.vehicles.calibration` (hover throttle from a hover),
:mod:`~gcs.vehicles.emulator` and :mod:`~gcs.vehicles.cli` (``gcs vehicle-emulator``),
:mod:`~gcs.vehicles.forward` (QGroundControl alongside: ``--mavlink-forward``),
:mod:`~gcs.vehicles.paramfile` (``gcs vehicle params``: the parameter files).
pymavlink is imported only by the link and the emulator (:mod:`~gcs.vehicles._mav`).
"""
