"""The in-process engine: the same nodes, links, MAVLink frames and fault models as a
multi-process run, driven in one thread over an in-memory bus.

It exists for large seeded studies (hundreds of runs in seconds) and as the reference that the
multi-process runtime is tested against: for the same scenario and seed both give the same events
and trajectories (tests/system/test_e2e.py). It is not the main path: ``picket run`` always starts one
OS process per node.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from agents.dispatch import dispatch
from comms import keys
from comms.faults import FaultTimeline
from comms.link import FaultModel, Link, MemoryBus, MemoryTransport
from launch_scripts import exits
from launch_scripts.run.launcher import validate_file
from launch_scripts.run.summary import build, link_counts, policy_verdict
from picket import kinds, nodes, rng, runinfo
from picket.config import ConfigError
from picket.contracts import ScenarioSpec
from picket.scenarios.load import resolve


class _Bus:
    """One run's nodes on an in-memory bus: the world's link, every node's, and their names."""

    def __init__(self, sc: ScenarioSpec, run_id: str, fault_model: FaultModel | None):
        bus = MemoryBus()
        n = sc.n_robots
        table = nodes.sysid_table(n, len(sc.intruders))
        self.events: list[dict[str, Any]] = []
        self.world: Any = kinds.world_class(kinds.of(sc))(sc, run_id, self.events.append)
        robot_cls = kinds.robot_class(kinds.of(sc))
        intruder_cls = kinds.intruder_class(kinds.of(sc)) if sc.intruders else None
        base_faults = kinds.base_faults(sc)
        # every batch on the bus is unpacked once for all its receivers (each still counts it, and the
        # fault models judge it per link as in processes); emptied every tick
        self.memo: dict[bytes, Any] = {}
        self.wlink = Link(MemoryTransport(bus), nodes.WORLD, nodes.WORLD_SYSID, table, decode_memo=self.memo)
        self.wlink.subscribe(keys.cmd_all(run_id))
        self.robots = [robot_cls(sc, run_id, i) for i in range(1, n + 1)]
        intruders = ([intruder_cls(sc, run_id, j) for j in range(1, len(sc.intruders) + 1)]
                     if intruder_cls is not None else [])
        self.links: dict[str, Link] = {}
        for node in [*self.robots, *intruders]:
            fm = (fault_model or FaultTimeline(sc.seed, sc.dt, base_faults)) if node in self.robots else None
            lk = Link(MemoryTransport(bus), node.name, nodes.sysid_of(table, node.name), table, fm,
                      decode_memo=self.memo)
            for key, faulty in node.subscriptions():
                lk.subscribe(key, faulty)
            self.links[node.name] = lk
        self.by_name: dict[str, Any] = {nd.name: nd for nd in [*self.robots, *intruders]}
        self.dead: set[str] = set()

    @staticmethod
    def drain(lk: Link) -> list[Any]:
        out = []
        while (a := lk.recv(0.0)) is not None:
            out.append(a)
        return out

    def tick(self, before_integrate: Any = None) -> None:
        """One lock-step tick: observations, every node's answer, the neighbour exchange, commands,
        integration."""
        world, links = self.world, self.links
        self.memo.clear()
        for key, msgs in world.observations():
            self.wlink.send(key, msgs)
        for name in world.kill_requests:  # no process to end in one thread: the node just stops
            self.dead.add(name)
        world.kill_requests.clear()
        # every node takes its observation (intruders answer at once), robots publish their state
        for name, node in self.by_name.items():
            if name in self.dead:
                continue
            for arr in self.drain(links[name]):
                dispatch(node, links[name], arr)
        # robots take their neighbours' states, then decide
        for name, node in self.by_name.items():
            lk = links[name]
            if node in self.robots and name not in self.dead:
                for arr in self.drain(lk):
                    dispatch(node, lk, arr)
                assert not node.waiting_for(), "in-process delivery is synchronous"
                node.settle()
                for key, msgs in node.decide():
                    lk.send(key, msgs)
        for arr in self.drain(self.wlink):
            world.on_command(arr.sender, arr.delivered)
        if before_integrate is not None:
            before_integrate(world)
        world.integrate(world.expected())


def run_inprocess(sc: ScenarioSpec, run_id: str = "inproc", fault_model: FaultModel | None = None,
                  max_ticks: int | None = None, before_integrate: Any = None) -> dict[str, Any]:
    """Run a resolved scenario to the end. Returns the world's result plus events and link reports.

    Robots' links get the scenario's fault timeline (one instance each, as in separate processes)
    unless ``fault_model`` is given. Kills are applied by the world (no process to end here).
    ``before_integrate(world)``: called every tick once the world holds the tick's commands (a study
    that reads them: launch_scripts/outcomes/igd_exact.py)."""
    b = _Bus(sc, run_id, fault_model)
    ticks = 0
    while not b.world.done() and (max_ticks is None or ticks < max_ticks):
        b.tick(before_integrate)
        ticks += 1
    res = b.world.result()
    res["events"] = b.events
    res["digest"] = b.world.trajectory_digest()
    res["links"] = {name: lk.report() for name, lk in b.links.items()}
    res["agents"] = {name: node.result() for name, node in b.by_name.items()}
    return res


def run_to_dir(scenario_path: str, seed: int | None, out: str, run_id: str) -> dict[str, Any]:
    """One run with this engine, written like a ``picket run``: ``<out>/<run_id>/summary.json``
    (the launcher's fields that do not depend on processes, ``"engine": "inprocess"``) and
    ``events.jsonl``. For experiment sweeps too large for real processes; the sweep's rows are
    the same for either engine (same trajectory digest, tests/sweep/test_sweep.py)."""
    t0 = time.monotonic()
    rng.reset_drawn()
    sc = resolve(validate_file(scenario_path), seed, Path(scenario_path).parent)
    rd = Path(out) / run_id
    rd.mkdir(parents=True, exist_ok=True)
    r = run_inprocess(sc, run_id)
    links, decode = link_counts({}, {name: {"link": rep} for name, rep in r["links"].items()})
    verdict = policy_verdict(r["agents"]) or ("finished", exits.OK, "")
    summary = {**build(sc, run_id, rng.drawn(), verdict, time.monotonic() - t0, {**r, "trajectory_digest": r["digest"]},
                       links, decode, r["agents"]),
               "engine": "inprocess", "recording": None}
    runinfo.write_text_atomic(rd / runinfo.EVENTS, "".join(json.dumps(ev, sort_keys=True) + "\n" for ev in r["events"]))
    runinfo.write_json_atomic(rd / runinfo.SUMMARY, summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    """``python -m launch_scripts.run.engine SCENARIO --seed S --out DIR --run-id ID``"""
    ap = argparse.ArgumentParser(prog="python -m launch_scripts.run.engine")
    ap.add_argument("scenario")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--out", default="runs")
    ap.add_argument("--run-id", required=True)
    a = ap.parse_args(argv)
    try:
        return int(run_to_dir(a.scenario, a.seed, a.out, a.run_id)["exit_code"])
    except ConfigError as e:
        print(f"picket: {e}", file=sys.stderr)
        return exits.BAD_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
