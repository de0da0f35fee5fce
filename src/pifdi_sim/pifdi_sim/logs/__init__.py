"""Autopilot flight logs into pifdi bags: ``pifdi-import LOG [-o BAG]``.

* :mod:`.ardupilot` reads an ArduPilot DataFlash ``.bin`` (pymavlink), :mod:`.px4` a PX4
  ULog ``.ulg`` (pyulog), both into a :class:`.common.FlightLog` (log times, body FRD /
  world NED, the outputs as logged, the events, the parameters);
* :mod:`.vehicle` turns the log's parameters into the motor layout, the output-to-command
  normalisation and a vehicle params file;
* :mod:`.passthrough` finds ArduPilot SITL's RC-passthrough motor failure in the
  parameter changes and rebuilds the failed motor's command from the others;
* :mod:`.importer` is the command: it writes the rosbag2 MCAP and the params file.

docs/logs.md describes the steps from a log to a replay.
"""
