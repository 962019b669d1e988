"""``picket fault RUN KIND [TARGET] [options]``: inject a fault into a running run and wait for the
world's acknowledgement (FAULT_ACK), which names the tick from which the fault acts, or why it
was rejected. The CLI resends the request (same id) until the world answers or ``--wait`` s pass,
so an injection made while the run is still starting is applied at tick 0, never lost."""

from __future__ import annotations

import argparse
import dataclasses
import json
import secrets
import sys
import time
from pathlib import Path
from typing import Any, get_args

from comms import access, keys
from comms.session import ZenohEndpoints, open_session
from launch_scripts import exits
from launch_scripts.run import runref
from picket import nodes, runinfo
from picket.config import ConfigError, read_text
from picket.config import load as _load
from picket.faultspec import FaultKind, FaultSpec
from picket.scenarios.load import loads


def replayed_faults(events: str | Path) -> tuple[FaultSpec, ...]:
    """The runtime fault injections recorded in an events.jsonl, as timeline entries, and the
    batches lost on a real radio plane (``radio_lost``), each a drop (p = 1) of its one directed
    link for its one tick."""
    out = []
    for n, line in enumerate(read_text(events, "--replay-faults").splitlines(), 1):
        try:
            ev = json.loads(line)
        except ValueError:
            raise ConfigError("--replay-faults", f"line {n} is not JSON") from None
        if ev.get("type") == "fault_injected":
            d = dict(ev["fault"])
            d["source"] = "replay"
            out.append(_load(FaultSpec, d, f"--replay-faults line {n}"))
        elif ev.get("type") == "radio_lost":
            d = {"kind": "drop", "p": 1.0, "links": [ev.get("link")], "start": ev.get("start"), "end": ev.get("end"),
                 "source": "trace"}
            out.append(_load(FaultSpec, d, f"--replay-faults line {n}"))
    return tuple(out)


def waiting_for_every_batch(sc: Any) -> Any:
    """``sc`` for the replay of a radio trace: its robots wait for every batch the trace does not
    drop (``runtime.neighbour_deadline`` raised to ``command_deadline``, 5 s by default). The trace
    already holds every batch that came too late on the real radio; in the replay a batch that
    waits out a short deadline (a process descheduled for 0.1 s on a busy machine) would be a loss
    the trace does not have, and the replay would no longer be exact (docs/radio.md)."""
    rt = sc.runtime
    if rt.neighbour_deadline >= rt.command_deadline:
        return sc
    return dataclasses.replace(sc, runtime=dataclasses.replace(rt, neighbour_deadline=rt.command_deadline))


#: s between resends of an unanswered request
RESEND = 0.5


def add_parser(sub: Any) -> None:
    f = sub.add_parser("fault", help="inject a fault into a running run (the world acknowledges it)")
    f.add_argument("run", help="the run: its directory, or its run id under --out")
    f.add_argument("kind", choices=list(get_args(FaultKind)))
    f.add_argument("target", nargs="?", default=None, help="kill: the robot (r3 or robot-3)")
    f.add_argument("--out", default="runs", help="parent directory of the runs (default runs)")
    f.add_argument("--at", default=None, help="jam centre X,Y (m)")
    f.add_argument("--radius", type=float, default=None, help="jam or range radius (m)")
    f.add_argument("--p", type=float, default=None, help="drop probability")
    f.add_argument("--p-gb", type=float, default=0.1, help="burst: P(good -> bad) per frame (default 0.1)")
    f.add_argument("--p-bg", type=float, default=0.3, help="burst: P(bad -> good) per frame (default 0.3)")
    f.add_argument("--loss-good", type=float, default=0.0, help="burst: loss in the good state (default 0)")
    f.add_argument("--loss-bad", type=float, default=1.0, help="burst: loss in the bad state (default 1)")
    f.add_argument("--groups", default=None, help="partition groups, e.g. r1,r2:r3,r4,r5")
    f.add_argument("--ticks", type=int, default=1, help="latency (ticks)")
    f.add_argument("--jitter", type=int, default=0, help="latency jitter (ticks)")
    f.add_argument("--for", dest="for_s", type=float, default=None, help="duration (s); default: to the end")
    f.add_argument("--wait", type=float, default=10.0, help="s to wait for the world's answer (default 10)")
    f.set_defaults(fn=cmd_fault)


def spec_of(a: argparse.Namespace, n_robots: int) -> FaultSpec:
    """The timeline entry the options describe (ConfigError naming the option when one is missing)."""
    kw: dict[str, Any] = {"kind": a.kind, "start": 0.0, "end": a.for_s, "source": "runtime"}
    if a.kind == "jam":
        if a.at is None or a.radius is None:
            raise ConfigError("jam", "needs --at X,Y and --radius R")
        try:
            x, y = (float(v) for v in a.at.split(","))
        except ValueError:
            raise ConfigError("--at", f"wants X,Y in m, not {a.at!r}") from None
        kw.update(center=(x, y), radius=a.radius)
    elif a.kind == "drop":
        if a.p is None:
            raise ConfigError("drop", "needs --p P")
        kw["p"] = a.p
    elif a.kind == "burst":
        kw.update(p_gb=a.p_gb, p_bg=a.p_bg, loss_good=a.loss_good, loss_bad=a.loss_bad)
    elif a.kind == "range":
        kw["radius"] = a.radius if a.radius is not None else 0.0
    elif a.kind == "latency":
        kw.update(ticks=a.ticks, jitter=a.jitter)
    elif a.kind == "partition":
        if not a.groups:
            raise ConfigError("partition", "needs --groups r1,r2:r3,r4,r5")
        kw["groups"] = tuple(tuple(n.strip() for n in g.split(",") if n.strip()) for g in a.groups.split(":"))
    elif a.kind == "kill":
        if not a.target:
            raise ConfigError("kill", f"needs a robot, e.g. `kill r3` (robots are r1..r{n_robots})")
        t = a.target.strip()
        if not (t.startswith("r") or t.startswith("robot-")) or not t.split("-")[-1].lstrip("r").isdigit():
            raise ConfigError("kill", f"kills a robot, r1..r{n_robots}, not {t!r} (an intruder cannot be killed)")
        kw["node"] = "r" + t.split("-")[-1].lstrip("r")
        kw["end"] = None
    spec = FaultSpec(**kw)
    robots = {f"r{i}" for i in range(1, n_robots + 1)}
    bad = [n for n in ([spec.node] if spec.node else []) + [n for g in spec.groups for n in g] if n not in robots]
    if bad:
        raise ConfigError(a.kind, f"no robot {bad[0]!r} in this run (robots are r1..r{n_robots})")
    return spec


def cmd_fault(a: argparse.Namespace) -> int:
    """Exit 0: applied (the tick is printed); 1: rejected, or no answer within --wait; 2: bad input."""
    run_dir = runref.resolve(a.run, a.out, wait=a.wait)
    if (run_dir / runinfo.SUMMARY).exists():
        raise ConfigError("run", f"{run_dir.name} has already ended")
    info = runinfo.RunInfo.read(run_dir)
    sc = loads((run_dir / runinfo.SCENARIO).read_text())
    spec = spec_of(a, sc.n_robots)
    try:
        key = info.key(run_dir)
    except (OSError, ValueError) as e:
        raise ConfigError("run", f"{info.run_id} is signed but its key is not readable ({e}); has it ended?") from None
    table = nodes.sysid_table(sc.n_robots, len(sc.intruders))
    ack, why = _inject(info, spec, sc.dt, table, key, a.wait, run_dir)
    if ack is None:
        print(f"picket: {a.kind} not acknowledged by run {info.run_id}: {why}", file=sys.stderr)
        return exits.FAILED
    if not ack.applied:
        reason = ack.reason.decode() if isinstance(ack.reason, bytes) else ack.reason
        print(f"picket: run {info.run_id} rejected the {a.kind}: {reason}", file=sys.stderr)
        return exits.FAILED
    print(f"picket: {a.kind} applied to run {info.run_id} from tick {ack.tick} (t = {ack.tick * sc.dt:.3f} s)",
          file=sys.stderr)
    return exits.OK


def _inject(info: Any, spec: FaultSpec, dt: float, table: dict[int, str], key: bytes | None, wait: float,
            run_dir: Any) -> tuple[Any, str]:
    """Send the request until its FAULT_ACK comes: (ack, "") or (None, why not)."""
    from comms.faults import event_from_spec  # noqa: PLC0415 - pymavlink: only to send a fault (--help stays fast)
    from comms.link import Link, ZenohTransport  # noqa: PLC0415 - pymavlink: only to send a fault (--help stays fast)
    req = secrets.randbits(31) | 1  # not a random choice of the simulation: only names the request
    sysid_of = {v: k for k, v in table.items()}
    frame = event_from_spec(spec, 0, dt, sysid_of, request=req)
    ep = ZenohEndpoints(connect=tuple(info.endpoints["connect"]), mode="client")
    with open_session(ep, **access.credentials(info, run_dir, nodes.OPERATOR)) as session:
        tr = ZenohTransport(session)
        link = Link(tr, nodes.OPERATOR, nodes.OPERATOR_SYSID, table, signing_key=key)
        link.subscribe(keys.fault_ack(info.run_id))
        deadline = time.monotonic() + wait
        resend = 0.0
        try:
            while (now := time.monotonic()) < deadline:
                if now >= resend:
                    link.send(keys.fault(info.run_id), [frame])
                    resend = now + RESEND
                arr = link.recv(min(0.1, max(0.0, deadline - now)))
                for m in (arr.delivered if arr is not None else []):
                    if m.get_type() == "FAULT_ACK" and m.request == req:
                        return m, ""
                if (run_dir / runinfo.SUMMARY).exists():
                    return None, "the run ended before the world applied it"
        finally:
            tr.close()
    return None, f"no answer from the world within {wait:g} s (is the run still starting, or stalled?)"
