"""A toy kind, end to end (docs/architecture.md, "Adding a kind"): n robots chase one target that
drifts at a constant velocity; a robot captures it within ``capture_radius`` m.

Each layer is one module, as a kind inside picket has one folder per layer:
    scenario.py   the scenario file's dataclass, parse / check / resolve   (picket/scenarios/<kind>.py)
    world.py      the world node: truth, observations, commands, events     (world/<kind>/)
    robot.py      the robot node: a pure law and its shell                  (agents/<kind>/)
    telemetry.py  its Rerun stream and blueprint                            (comms/telemetry/<kind>.py)
    outcomes.py   its sweep columns, metrics, report, `picket run` line     (launch_scripts/outcomes/<kind>.py)
and this file is its entry in the switchboard. Inside picket the entry goes in picket/kinds.py;
this one is registered from outside with ``PICKET_KINDS=pursuit`` (and ``tests/kinds`` on the
Python path), which every process of a run inherits.
"""

from picket import kinds

kinds.add(kinds.Kind(
    "pursuit", "pursuit.scenario", "PursuitScenario", "pursuit.world:PursuitWorld", "pursuit.robot:PursuitRobot",
    None, "pursuit.outcomes:OUTCOMES", "pursuit.telemetry:PursuitTelemetry",
    ("captured", "capture_time", "min_distance"), "pursuit"))
