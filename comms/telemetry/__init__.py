"""All of picket's Rerun code, one package, so the next rerun-sdk API change touches it alone.

Every process logs into the same recording: application id ``picket`` and the run id as the
recording id. Each process writes its own part file (``parts/<node>.rrd``); the launcher merges
them into ``recording.rrd`` when the run ends. Live viewing (``picket run --viewer/--serve``) adds a
gRPC sink. Logging is batched: one ``Points2D`` for the whole swarm per tick, one ``Scalars`` per
agent per tick. The kind-independent part is core.py; each kind's entities, blueprint and stream class
are in its own module (intercept.py, igd.py, nav.py), and blueprint.py has the layout as data."""

from __future__ import annotations

from comms.telemetry.core import APP_ID, LINK_COLOURS, TelemetryCore, exit_if_stuck
from comms.telemetry.files import merge, read_entities, recording_ids, rerun_exe, timeline_max, verify

#: A process's Rerun stream without a kind's logging calls (a kind's own class adds them:
#: picket/kinds.py names it, e.g. comms.telemetry.igd.IgdTelemetry).
Telemetry = TelemetryCore


__all__ = ["APP_ID", "LINK_COLOURS", "Telemetry", "exit_if_stuck", "merge",
           "recording_ids", "read_entities", "rerun_exe", "timeline_max", "verify"]
