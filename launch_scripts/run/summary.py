"""summary.json: what a run did, built from the results its processes wrote (results/*.json),
events.jsonl and the launcher's view of each process; the recording parts merged. Used by the
launcher at the end of a run and by ``picket repair`` for a run whose launcher died."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

from comms import telemetry
from launch_scripts import exits
from picket import kinds, runinfo
from picket.proc import usage
from picket.runinfo import write_json_atomic
from picket.versions import stack as versions


def _load_json(p: Path) -> Any:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def summarise(run_dir: Path, sc: Any, rid: str, children: list[Any], status: str, code: int,
               reason: str, wall: float, cpu_spawned: float | None = None,
               resolve_draws: list[str] | None = None) -> dict[str, Any]:
    res_dir = run_dir / runinfo.RESULTS
    world = _load_json(res_dir / "world.json") or {}
    agents = {ch.node: _load_json(res_dir / f"{ch.node}.json") for ch in children[1:]}
    links, decode = link_counts(world, agents)
    security = _security({"world": world, **agents}, sc)
    rec = run_dir / runinfo.RECORDING
    rec_err = _merge_recording(run_dir, rec)
    timing = world.get("timing") or {}
    ticks, loop_s = timing.get("ticks") or 0, timing.get("loop_s")
    draws = set(resolve_draws or []) | set(world.get("draws") or [])
    for r in agents.values():
        draws |= set((r or {}).get("draws") or [])
    if status == "finished" and (pv := policy_verdict(agents)):
        status, code, reason = pv
    if world.get("status") == "disk_full":
        status, code = "disk_full", exits.FAILED
        reason = (f"the disk is full: the run stopped at tick {world.get('ticks')}; {runinfo.EVENTS} and "
                  f"results are whole up to there (free space in {run_dir.parent})")
    radio = radio_trace(run_dir, sc, agents)
    summary = {
        **build(sc, rid, sorted(draws), (status, code, reason), wall, world, links, decode,
                {k: {kk: vv for kk, vv in (v or {}).items() if kk not in ("link", "radio_lost", "radio_late")}
                 for k, v in agents.items()}),
        "radio": radio,
        "processes": [_process_row(ch, children[0], run_dir) for ch in children],
        "tick_rate_hz": (ticks / loop_s) if loop_s else None,
        "security": security,
        "recording": runinfo.RECORDING if rec.exists() else None,
        "recording_error": rec_err,
        # cpu_s, maxrss_kib of each process (picket.proc.usage); the launcher's includes the router
        "usage": {"launcher": {**usage(), "cpu_start_s": cpu_spawned}, "world": world.get("usage"),
                  **{k: (v or {}).get("usage") for k, v in agents.items()}},
    }
    for r in [*(run_dir / runinfo.RESULTS).glob(".*.reserve"), runinfo.reserve_path(run_dir, runinfo.SUMMARY)]:
        runinfo.release(r)  # the space held for the outputs (a killed node's too)
    try:
        write_json_atomic(run_dir / runinfo.SUMMARY, summary)
    except OSError as e:
        summary["status"], summary["exit_code"] = "disk_full", exits.FAILED
        summary["reason"] = f"the disk is full: cannot write {run_dir / runinfo.SUMMARY} ({e.strerror})"
    return summary


#: the event of a batch lost on a real radio plane (events.jsonl; ``--replay-faults`` replays it)
RADIO_LOST = "radio_lost"


def radio_trace(run_dir: Path, sc: Any, agents: dict[str, Any]) -> dict[str, Any]:
    """The radio plane of the run (``runtime.radio``). With a radio plane, every batch a robot
    lost on it (results: ``radio_lost``) is appended to events.jsonl as a ``radio_lost`` event,
    ``{"tick", "link": "sender->receiver", "start", "end"}`` (s: the one tick it covers), in
    (tick, receiver, sender) order, and the section says that the run depends on timing."""
    rt = sc.runtime
    if rt.radio == "shared":
        return {"plane": rt.radio, **_replay(sc, agents)}
    lost = sorted((int(t), r, str(j)) for r, res in agents.items() for j, t in (res or {}).get("radio_lost") or [])
    lines = "".join(json.dumps({"type": RADIO_LOST, "tick": t, "link": f"{j}->{r}", "start": t * sc.dt,
                                "end": (t + 1) * sc.dt}, sort_keys=True) + "\n" for t, r, j in lost)
    with open(run_dir / runinfo.EVENTS, "a") as f:
        f.write(lines)
    per = Counter(f"{j}->{r}" for _, r, j in lost)
    late = Counter(f"{j}->{r}" for r, res in agents.items() for j, _t in (res or {}).get("radio_late") or [])
    return {"plane": rt.radio, "link": rt.radio_link, "lost": len(lost), "lost_per_link": dict(sorted(per.items())),
            "late": sum(late.values()), "late_per_link": dict(sorted(late.items())),
            "ticks_traced": {r: (res or {}).get("ticks") for r, res in sorted(agents.items())
                             if "radio_lost" in (res or {})},
            "deterministic": False,
            "note": "real losses depend on timing: this run is replayed exactly by "
                    "`picket run SCENARIO --replay-faults events.jsonl` on the shared plane"}


def _replay(sc: Any, agents: dict[str, Any]) -> dict[str, Any]:
    """A replayed radio trace (``--replay-faults``): how many batches it drops, and whether the
    replay is exact: no robot waited out its neighbour deadline (a batch that did was used late,
    which the real run did not do)."""
    n = sum(1 for f in sc.faults if f.source == "trace")
    if not n:
        return {}
    waits = sum(int((res or {}).get("neighbour_timeouts") or 0) for res in agents.values())
    return {"replay": {"trace_batches": n, "neighbour_deadline": sc.runtime.neighbour_deadline,
                       "neighbour_timeouts": waits, "exact": waits == 0}}


def build(sc: Any, rid: str, draws: list[str], verdict: tuple[str, int, str], wall: float,
          world: dict[str, Any], links: dict[str, Any], decode: dict[str, Any],
          agents: dict[str, Any]) -> dict[str, Any]:
    """The fields of summary.json either engine gives: the run's identity and verdict (status,
    exit code, reason), what the world's result says (the kind's own fields: picket/kinds.py),
    frames per directed link, decode counters and each agent's results."""
    status, code, reason = verdict
    return {
        "run_id": rid, "scenario": sc.name, "kind": kinds.name_of(sc), "seed": sc.seed,
        "seed_drives": draws, "status": status, "exit_code": code, "reason": reason,
        "wall_s": round(wall, 3),
        **{k: world.get(k) for k in ("killed", "lost", "lost_wall_time", "rejoined", "faults", "link_view",
                                     "ticks", "sim_time")},
        **kinds.summary_fields(sc, world),
        "missing_commands": world.get("missing_commands"),
        "trajectory_digest": world.get("trajectory_digest"),
        "links": dict(sorted(links.items())),
        "decode": decode,
        "agents": agents,
        "versions": versions(),  # the software stack (picket/versions.py)
    }


def policy_verdict(agents: dict[str, Any]) -> tuple[str, int, str] | None:
    """A finished run whose intruder policies failed (raised, or answered a non-finite velocity)
    at least once: (status "policy_errors", exits.FAILED, the reason naming each node and its error
    rate); None when no policy failed. ``agents``: node -> its results."""
    errs = {n: (int(r["policy_errors"]), int(r.get("policy_calls") or 0)) for n, r in sorted(agents.items())
            if (r or {}).get("policy_errors")}
    if not errs:
        return None
    return "policy_errors", exits.FAILED, "policy errors: " + ", ".join(
        f"{n}'s policy failed on {e} of {c} calls ({100 * e / max(c, 1):.3g} %; it stood still)"
        for n, (e, c) in errs.items()) + f"; the first traceback is in {runinfo.LOGS}/<node>.log"


def link_counts(world: dict[str, Any], agents: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Frames per directed link ("sender->receiver") and each node's decode counters, from the
    results the nodes wrote."""
    links: dict[str, Any] = {}
    decode: dict[str, Any] = {}
    for name, r in agents.items():
        if not r or "link" not in r:
            continue
        for sender, cnt in r["link"]["links_in"].items():
            links[f"{sender}->{name}"] = cnt
        decode[name] = r["link"]["decode"]
    if world.get("link"):
        decode["world"] = world["link"]["decode"]
    return links, decode


def _merge_recording(run_dir: Path, rec: Path) -> str | None:
    """Merge the nodes' .rrd parts into the run's one recording; on failure keep the parts (nothing
    is lost) and return the error."""
    parts = sorted((run_dir / runinfo.PARTS).glob("*.rrd"))
    if not parts:
        return None
    try:
        telemetry.merge(parts, rec)
        for p in parts:
            p.unlink()
        (run_dir / runinfo.PARTS).rmdir()
    except Exception as e:  # keep the parts: nothing is lost
        return f"merge failed: {e}"
    return None


def _process_row(ch: Any, world: Any, run_dir: Path) -> dict[str, Any]:
    """One process of the run as summary.json lists it (its exit measured from the world's)."""
    return {"node": ch.node, "pid": ch.proc.pid, "exit_code": ch.exit_code,
            "killed_by_fault": ch.killed, "crashes": ch.crashes, "restarts": ch.restarts,
            "exit_after_world_s": (round(ch.t_exit - world.t_exit, 3)
                                   if ch.t_exit is not None and world.t_exit is not None else None),
            "argv": ch.argv[len(ch.prefix) + 1:],
            **({"place": ch.prefix} if ch.prefix else {}),
            "log": str(ch.log.relative_to(run_dir))}


def _security(results: dict[str, Any], sc: Any) -> dict[str, Any]:
    """Frames refused for authenticity over the run: by claimed sender and reason, and by receiver."""
    by_sender: dict[str, dict[str, int]] = {}
    by_receiver: dict[str, int] = {}
    for node, r in results.items():
        sec = ((r or {}).get("link") or {}).get("security") or {}
        by_receiver[node] = int(sec.get("rejected_total", 0))
        for sender, d in (sec.get("rejected") or {}).items():
            for reason, n in d.items():
                by_sender.setdefault(sender, {})[reason] = by_sender.setdefault(sender, {}).get(reason, 0) + n
    return {"signed": bool(sc.runtime.signing), "rejected_total": sum(by_receiver.values()),
            "by_sender": dict(sorted(by_sender.items())), "by_receiver": dict(sorted(by_receiver.items()))}
