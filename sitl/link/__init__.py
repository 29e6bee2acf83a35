"""MAVLink 2 link of the simulated vehicle.

The vehicle speaks MAVLink 2 over UDP like an ArduCopter SITL: :mod:`sitl.link.server`
runs the main loop (datagrams in, :meth:`sitl.vehicle.Vehicle.step`, telemetry out),
:mod:`~sitl.link.peers` keeps one parser and one sender per ground station,
:mod:`~sitl.link.telemetry` schedules the streamed messages in simulation time and the
services :mod:`~sitl.link.commands`, :mod:`~sitl.link.params`, :mod:`~sitl.link.logs`,
:mod:`~sitl.link.ftp` and :mod:`~sitl.link.signing` answer the protocol's requests.
``docs/sitl.md`` describes the behaviour seen from a ground station.
"""
