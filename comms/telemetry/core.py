"""The kind-independent part of picket's Rerun stream: sinks, time, batching, the comms graph,
the events, the intruders' decisions and the blueprint. Every Rerun call of picket is in this
package (comms/telemetry/), so the next rerun-sdk API change touches it alone."""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from comms.telemetry import blueprint as bp

APP_ID = "picket"

GREEN = (40, 200, 80)
RED = (230, 50, 50)
BLUE = (60, 120, 230)
ORANGE = (250, 150, 30)
GREY = (150, 150, 150)

#: the state of a directed link in a tick (comms/faults.py verdict reasons, plus up/delayed/dead)
#: and its colour on the map; metrics/links/<state> counts the links in each state every tick
LINK_COLOURS = {"up": (40, 200, 80), "delayed": (230, 210, 40), "drop": (230, 50, 50),
                "burst": (200, 30, 120), "jam": (160, 60, 230), "partition": (250, 150, 30),
                "range": (110, 110, 110), "dead": (60, 60, 60)}

class Columns:
    """Rows of one entity buffered for ``send_columns`` (0.4 µs a row instead of tens of µs a
    ``log`` call): per row a tick and a list of values (scalars), or points (and per-row colours)."""

    def __init__(self, entity: str, kind: str):
        self.entity, self.kind = entity, kind
        self.ticks: list[int] = []
        self.rows: list[np.ndarray] = []
        self.colors: list[Any] = []

    def add(self, tick: int, row: Any, colors: Any = None) -> None:
        self.ticks.append(int(tick))
        self.rows.append(np.asarray(row, float))
        if colors is not None:
            self.colors.append(colors)

    def flush(self, rr: Any, rec: Any, dt: float) -> None:
        if not self.ticks:
            return
        t = np.asarray(self.ticks)
        idx = [rr.TimeColumn("tick", sequence=t), rr.TimeColumn("sim_time", duration=t * dt)]
        if self.kind == "scalars":
            lens = [len(r) for r in self.rows]
            cols = rr.Scalars.columns(scalars=np.concatenate(self.rows)).partition(lens)
            rec.send_columns(self.entity, indexes=idx, columns=cols)
        elif self.kind == "arrows":  # rows of [origin x, y, vector x, y]
            a = np.asarray(self.rows).reshape(-1, 4)
            cols = list(rr.Arrows2D.columns(origins=a[:, :2], vectors=a[:, 2:]).partition([1] * len(a)))
            rec.send_columns(self.entity, indexes=idx, columns=cols)
        else:
            pts = [r.reshape(-1, 2) for r in self.rows]
            lens = [len(p) for p in pts]
            cols = list(rr.Points2D.columns(positions=np.concatenate(pts)).partition(lens))
            if self.colors:
                cols += list(rr.Points2D.columns(colors=np.concatenate(self.colors)).partition(lens))
            rec.send_columns(self.entity, indexes=idx, columns=cols)
        self.ticks, self.rows, self.colors = [], [], []


#: bytes that must stay free beside a recording file: below, the recording stops (rerun's batcher
#: writes up to ~1 MiB at a time, and the run's results must still fit)
LOW_SPACE = 2 * 1024 * 1024


class _TimedStream:
    """A recording stream whose time (``tick``, ``sim_time``) is set when something is logged at
    it, not every tick: most ticks log only to buffered columns, which carry their own times, and
    two ``set_time`` calls a tick per process were a measured part of Rerun's cost
    (docs/performance.md). Everything else goes to the stream as it is."""

    def __init__(self, rec: Any):
        self._rec = rec
        self._due: tuple[int, float] | None = None

    def at(self, tick: int, sim_time: float) -> None:
        self._due = (tick, sim_time)

    def log(self, entity: str, *args: Any, static: bool = False, **kw: Any) -> None:
        if not static and self._due is not None:
            tick, t = self._due
            self._rec.set_time("tick", sequence=tick)
            self._rec.set_time("sim_time", duration=t)
            self._due = None
        self._rec.log(entity, *args, static=static, **kw)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rec, name)


class TelemetryCore:
    """A process's Rerun recording stream, or a no-op when disabled.

    Per-tick data (positions, scalars) is buffered and sent as columns every ``flush_every``
    ticks and at ``close()``; styles and labels that do not change are logged once, static.
    ``grpc_url``: also stream live to a viewer; ``close`` waits at most ``flush_timeout`` s for it.
    """

    def __init__(self, run_id: str, node: str, path: str | Path | None, grpc_url: str | None = None,
                 enabled: bool = True, flush_every: int = 100, flush_timeout: float = 5.0):
        self.node = node
        self.enabled = enabled and (path is not None or grpc_url is not None) \
            and os.environ.get("RERUN", "").lower() != "off"
        self.rec: Any = None
        self.dt = 1.0
        self.tick = 0
        self.flush_every = flush_every
        self.flush_timeout = flush_timeout
        self._cols: dict[str, Columns] = {}
        self._static_done: set[str] = set()
        self.path = None if path is None else Path(path)
        self.stopped: str | None = None  # why the recording stopped early (a nearly full disk)
        if not self.enabled:
            return
        import rerun as rr  # noqa: PLC0415 - rerun takes ~0.5 s to import; not every process records

        self.rr = rr
        self.rec = _TimedStream(rr.RecordingStream(APP_ID, recording_id=run_id))
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            # No footer on a part: the footer's manifest (one entry per chunk) is held in memory
            # for the whole run (+1.1 KB a tick in the world). The merge writes
            # recording.rrd with its footer; a part reads back with RrdReader.stream().
            sinks.append(rr.FileSink(str(path), write_footer=False))
        if grpc_url:
            sinks.append(rr.GrpcSink(grpc_url))
        self.rec.set_sinks(*sinks)

    # ---- time
    def set_tick(self, tick: int, dt: float) -> None:
        if self.rec is None:
            return
        if tick // self.flush_every != self.tick // self.flush_every or tick == 0:
            if self._disk_low():
                self._stop(f"the disk is nearly full (< {LOW_SPACE // 1024} KiB free) at tick {tick}")
                return
            self.flush_columns()
        self.tick, self.dt = int(tick), float(dt)
        self.rec.at(int(tick), float(tick) * dt)

    def _disk_low(self) -> bool:
        """Whether the file sink's file system has less than LOW_SPACE bytes free."""
        if self.path is None:
            return False
        try:
            st = os.statvfs(self.path.parent)
        except OSError:
            return False
        return st.f_bavail * st.f_frsize < LOW_SPACE

    def _stop(self, why: str) -> None:
        """End the recording now (its file stays whole: rerun finalises it); every later call is a
        no-op. Rerun's writer, once the disk is full, stalls the process it logs from."""
        print(f"{self.node}: recording stopped: {why}", file=sys.stderr)
        self.stopped = why
        self._cols.clear()
        self.close()

    def _col(self, entity: str, kind: str) -> Columns:
        c = self._cols.get(entity)
        if c is None:
            c = self._cols[entity] = Columns(entity, kind)
        return c

    def flush_columns(self) -> None:
        if self.rec is None:
            return
        for c in self._cols.values():
            c.flush(self.rr, self.rec, self.dt)

    def _style(self, entity: str, **fields: Any) -> None:
        """Log unchanging styles (colours, radii, labels) of an entity once, static."""
        if entity in self._static_done:
            return
        self._static_done.add(entity)
        self.rec.log(entity, self.rr.Points2D.from_fields(**fields), static=True)

    def _flip(self, *roots: str) -> None:
        """2-D views draw y downwards and ignore ViewCoordinates (rerun#1387): flip the map so
        that y points up; logged values stay in world coordinates."""
        flip = self.rr.Transform3D(mat3x3=[[1, 0, 0], [0, -1, 0], [0, 0, 1]])
        for r in roots:
            self.rec.log(r, flip, static=True)

    # ---- generic helpers
    def text(self, entity: str, msg: str, level: str = "INFO") -> None:
        if self.rec is None:
            return
        self.rec.log(entity, self.rr.TextLog(msg, level=level))

    def points(self, entity: str, xy: np.ndarray, labels: Sequence[str] | None = None,
               colors: Any = None, radii: float | Sequence[float] = 0.15,
               class_ids: Sequence[int] | None = None, static: bool = False) -> None:
        if self.rec is None:
            return
        self.rec.log(entity, self.rr.Points2D(np.asarray(xy, float).reshape(-1, 2), labels=labels,
                                              colors=colors, radii=radii, class_ids=class_ids),
                     static=static)

    def strips(self, entity: str, strips: list[np.ndarray], colors: Any = None, radii: float = 0.03,
               static: bool = False) -> None:
        if self.rec is None:
            return
        self.rec.log(entity, self.rr.LineStrips2D([np.asarray(s, float) for s in strips],
                                                  colors=colors, radii=radii), static=static)

    # ---- the comms graph (every kind's world)
    def comms(self, segments: list[np.ndarray], states: list[str],
              jams: list[tuple[tuple[float, float], float]]) -> None:
        """The comms graph of this tick (one LineStrips2D, coloured by link state) and the jam zones."""
        if self.rec is None:
            return
        rr = self.rr
        cols = [LINK_COLOURS.get(s, (255, 255, 255)) for s in states]
        self.rec.log("world/comms", rr.LineStrips2D(segments, colors=cols, radii=0.05,
                                                      labels=states if len(states) <= 12 else None))
        if jams or "world/jams" in self._static_done:
            self._static_done.add("world/jams")
            self.rec.log("world/jams", rr.Ellipses2D(centers=[c for c, _ in jams],
                                                     half_sizes=[[r, r] for _, r in jams],
                                                     colors=[(160, 60, 230)]))

    def link_states(self, counts: dict[str, int]) -> None:
        """Per tick: how many directed neighbour links are in each state of LINK_COLOURS
        (metrics/links/<state>; zero included, so every series is continuous)."""
        if self.rec is None:
            return
        if "metrics/links" not in self._static_done:
            self._static_done.add("metrics/links")
            for s, c in LINK_COLOURS.items():
                self.rec.log(f"metrics/links/{s}", self.rr.SeriesLines(names=s, colors=[c]), static=True)
        for s in LINK_COLOURS:
            self._col(f"metrics/links/{s}", "scalars").add(self.tick, [counts.get(s, 0)])

    def radio_trace(self, tick: int, neighbours: Sequence[str], lost: Sequence[str]) -> None:
        """Per tick on a real radio plane (docs/radio.md), this robot's delivery trace:
        ``radio/<node>/lost/<sender>`` is 1 when the sender's batch of the tick was lost (it did not
        come before the robot decided), else 0; one buffered column per link."""
        if self.rec is None:
            return
        gone = set(lost)
        for j in neighbours:
            self._col(f"radio/{self.node}/lost/{j}", "scalars").add(tick, [1.0 if j in gone else 0.0])

    # ---- intruders (every kind that has them)
    def intruder_static(self) -> None:
        """An intruder's styles, logged at start-up: the first conversion of a process imports
        pandas (through pyarrow, ~0.5 s), which must happen before the lock-step, not in tick 0."""
        if self.rec is None:
            return
        base = f"agents/{self.node}"
        self.rec.log(f"{base}/velocity", self.rr.Arrows2D.from_fields(colors=[ORANGE], radii=[0.02]), static=True)
        self._style(f"{base}/target", radii=[0.12], colors=[RED], labels=[f"{self.node}'s target"])

    def intruder_decision(self, xy: Any, vel: tuple[float, float], target: Any = None,
                          note: str | None = None) -> None:
        """An intruder's decision this tick, under agents/x<j>: its commanded velocity (an arrow
        from its position, m/s drawn 1 s long), the point it heads for (``target``, m) and, when
        it decides something new, one line of text (``note``); batched as columns."""
        if self.rec is None or xy is None:
            return
        base = f"agents/{self.node}"
        o = np.asarray(xy, float).reshape(2)
        self._col(f"{base}/velocity", "arrows").add(self.tick, [o[0], o[1], float(vel[0]), float(vel[1])])
        self._col(f"{base}/speed", "scalars").add(self.tick, [float(np.hypot(*vel))])
        if target is not None:
            self._col(f"{base}/target", "points").add(self.tick, np.asarray(target, float).reshape(1, 2))
        if note:
            self.text(f"{base}/decisions", f"tick {self.tick}: {self.node} {note}")

    # ---- blueprint
    def send_views(self, layout: bp.Layout) -> None:
        """Send the run's blueprint (the world process does, once)."""
        if self.rec is None:
            return
        self.rec.send_blueprint(bp.build(layout))

    def close(self) -> None:
        """Flush and finalise the sinks, waiting at most ``flush_timeout`` s for a live viewer:
        a viewer that accepts the connection but stops reading (a frozen window) makes rerun's
        disconnect, and the interpreter's exit, wait for ever. The disconnect runs in a thread;
        when it does not end in time, the file sink is already finalised (measured: the part
        verifies) and ``exit_now`` tells the process shell to end with os._exit."""
        if self.rec is None:
            return
        self.flush_columns()
        rec, self.rec = self.rec, None
        try:
            rec.flush(timeout_sec=self.flush_timeout)
        except RuntimeError:  # "Flush timed out": the viewer's part is lost, the file's is not
            pass
        th = threading.Thread(target=_disconnect, args=(rec,), name="rerun-disconnect", daemon=True)
        th.start()
        th.join(self.flush_timeout)
        if th.is_alive():
            TelemetryCore.exit_now = True

    #: set when a sink could not be closed in time: the process must end with os._exit (exit_if_stuck)
    exit_now = False


def _disconnect(rec: Any) -> None:
    try:
        rec.disconnect()
    except Exception:
        pass


def exit_if_stuck(code: int) -> int:
    """End the process at once when a telemetry sink could not be closed (TelemetryCore.close);
    else return ``code``. Every file and result is written before this is called."""
    if TelemetryCore.exit_now:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
