"""The launcher and supervisor of one run (its processes: launch_scripts/run/supervise.py).

It validates the scenario (a bad one is one line and exit 2, before any process starts), resolves
it, hosts the run's Zenoh router (one session in ``router`` mode on a free loopback port; every
node is a peer connected to it), starts the world and one OS process per robot and per intruder in
one process group, supervises them, and on the end of the run — finished, Ctrl-C, SIGTERM, a
crashed child — stops every process, merges the recording and writes ``summary.json``.

Children get SIGTERM from the kernel if the launcher dies (PR_SET_PDEATHSIG), so no orphan stays.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import secrets
import shlex
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from comms import access, keys
from comms.session import reaches_router
from launch_scripts import exits
from launch_scripts.run import fault_cli, radio_plane, router
from launch_scripts.run.outdir import writable_dir
from launch_scripts.run.summary import summarise
from launch_scripts.run.supervise import Child, Interrupted, Signals, Spawner, start_all, stop_all, supervise
from launch_scripts.run.viewer import Live, open_live
from picket import kinds, nodes, rng, runinfo
from picket.config import ConfigError
from picket.contracts import ScenarioSpec
from picket.proc import usage
from picket.runinfo import RunInfo
from picket.scenarios.common import check_seed
from picket.scenarios.load import dumps, read, resolve

#: bytes of disk held from the start for summary.json (runinfo.reserve; 12 KiB for 7 nodes),
#: plus 2 KiB a node
SUMMARY_RESERVE = 16 * 1024
#: Seconds the agents get to stop on their own after the world died (they must within 2 s).
WORLD_LOST_GRACE = 4.0


def validate_file(path: str | Path) -> ScenarioSpec:
    """Read and check a scenario file against the registries, and build every plug-in policy it
    names (its import and its constructor run here, before any process starts). Raises ConfigError."""
    sc = read(path)
    base = Path(path).parent
    kinds.check_names(sc)
    _probe_plugins(sc, base)
    return sc


def _probe_plugins(sc: Any, base: Path) -> None:
    """Build the intruder node of each plug-in intruder of ``sc`` in this process: a plug-in whose
    import or constructor fails — raises, calls ``sys.exit`` or raises KeyboardInterrupt — is a
    ConfigError naming it, not a run that starts and then loses that process."""
    plug = [j for j, it in enumerate(sc.intruders) if getattr(it, "policy", "") == "plugin"]
    if not plug:
        return
    from agents.process import make_node  # noqa: PLC0415 - agents and pymavlink: only for a plug-in (--help stays fast)

    rsc = resolve(sc, None, base)
    for j in plug:
        try:
            make_node("intruder", rsc, "validate", j + 1, None)
        except BaseException as e:  # noqa: B036 - SystemExit and KeyboardInterrupt from user code too
            what = f"exit({e.code})" if isinstance(e, SystemExit) else f"{type(e).__name__}: {e}"
            raise ConfigError(f"intruders[{j}].plugin", f"plug-in {sc.intruders[j].plugin_class!r} "
                              f"of {sc.intruders[j].plugin} failed to load or build: {what}") from None


def validate_table(data: dict[str, Any]) -> ScenarioSpec:
    """:func:`validate_file` for a scenario table (a dict as read from TOML) whose plug-in paths are
    absolute (launch_scripts.sweep.experiment.scenario_for makes them so). Raises ConfigError."""
    fd, tmp = tempfile.mkstemp(prefix="picket-scenario-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
        return validate_file(tmp)
    finally:
        os.unlink(tmp)


def parse_place(items: list[str] | tuple[str, ...]) -> dict[str, list[str]]:
    """``--place`` values, each ``NODE[,NODE...]=PREFIX``, as node -> the prefix's argv (shlex).

    A placed node's process is started as ``PREFIX python -m agents|world ...``, e.g.
    ``r1,r2=ip netns exec nsA`` or ``r3=ssh hostB``. Raises ConfigError on a malformed value or a
    node placed twice (the node names are checked against the scenario by ``check_place``)."""
    place: dict[str, list[str]] = {}
    for item in items:
        names, sep, prefix = item.partition("=")
        if not sep:
            raise ConfigError("--place", f"wants NODES=PREFIX (e.g. 'r1,r2=ip netns exec A'), not {item!r}")
        try:
            argv = shlex.split(prefix)
        except ValueError as e:
            raise ConfigError("--place", f"{item!r}: {e}") from None
        if not argv:
            raise ConfigError("--place", f"{item!r}: empty command prefix")
        nl = [n.strip() for n in names.split(",")]
        if not all(nl):
            raise ConfigError("--place", f"{item!r}: empty node name")
        for n in nl:
            if n in place:
                raise ConfigError("--place", f"node {n!r} placed twice")
            place[n] = argv
    return place


def check_place(place: dict[str, list[str]] | None, sc: ScenarioSpec) -> None:
    """Every placed node must be a node of the scenario (world, r1..rn, x1..xm). Raises ConfigError."""
    if not place:
        return
    names = [nodes.WORLD] + [nodes.robot(i) for i in range(1, sc.n_robots + 1)] \
        + [nodes.intruder(j) for j in range(1, len(sc.intruders) + 1)]
    for n in place:
        if n not in names:
            raise ConfigError("--place", f"no node {n!r} in this scenario (nodes are world, "
                              f"r1..r{sc.n_robots}"
                              + ("" if not sc.intruders else ", x1" if len(sc.intruders) == 1
                                 else f", x1..x{len(sc.intruders)}") + ")")
        if not isinstance(place[n], list) or not place[n] or not all(isinstance(a, str) for a in place[n]):
            raise ConfigError("--place", f"{n}: the prefix must be a non-empty list of strings")


def make_run_id(sc: ScenarioSpec) -> str:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return f"{sc.name}_s{sc.seed}_{stamp}_{secrets.token_hex(2)}"


@dataclass
class RunOutcome:
    code: int
    run_dir: Path
    reason: str
    summary: dict[str, Any] = field(default_factory=dict)
    live: Live = field(default_factory=Live)  # the live viewer / web server of the run, if any


def _make_run_dir(out: str | Path, rid: str, sc: Any) -> Path:
    """``out/rid`` made for a new run (ConfigError if ``rid`` is not a plain name, is taken, or
    ``out`` cannot be written): its sub-directories, the space held for summary.json, the
    resolved scenario."""
    try:
        keys.check_run_id(rid)
    except ValueError as e:
        raise ConfigError("--run-id", str(e)) from None
    run_dir = writable_dir(out) / rid
    if run_dir.exists():
        raise ConfigError("--run-id", f"{rid!r} is taken: {run_dir} exists (choose another id, or remove it)")
    run_dir.mkdir(parents=True, exist_ok=False)
    for d in (runinfo.PARTS, runinfo.RESULTS, runinfo.LOGS):
        (run_dir / d).mkdir()
    runinfo.reserve(runinfo.reserve_path(run_dir, runinfo.SUMMARY),
                    SUMMARY_RESERVE + 2048 * (sc.n_robots + len(sc.intruders)))
    (run_dir / runinfo.SCENARIO).write_text(dumps(sc))
    return run_dir


def run(scenario_path: str | Path, seed: int | None = None, out: str | Path = "runs",
        viewer: bool = False, telemetry: bool = True, run_id: str | None = None,
        connect: tuple[str, ...] = (), quiet: bool = False, timeout: float | None = None,
        viewer_url: str | None = None, replay_faults: str | Path | None = None,
        listen: tuple[str, ...] = (), place: dict[str, list[str]] | None = None,
        serve: bool = False, quiet_after: bool = False, tls: tuple[str, str, str] | None = None,
        radio_listen: tuple[str, ...] = ()) -> RunOutcome:
    """Run a scenario as one process per node. ``validate_file`` must have passed.

    ``replay_faults``: an ``events.jsonl`` whose runtime injections (``fault_injected``) are added
    to the timeline at the ticks they took effect, so a run with runtime faults can be replayed.

    Several hosts (docs/multihost.md): ``listen``: the endpoints the run's router listens on
    instead of a free loopback port; the children connect to them, so they must be addresses the
    children can reach (not 0.0.0.0). ``place``: node -> a command prefix put before that node's
    ``python -m ...`` (``parse_place``), e.g. ``["ip", "netns", "exec", "A"]`` or ``["ssh", "hostB"]``;
    a restart or a kill fault of a placed node uses the same process (and so the same prefix).
    ``tls``: (certificate, private key, CA) PEM files of a router on ``tls/`` endpoints, the only CA
    the children trust (docs/multihost.md). ``radio_listen``: the radio router's endpoints (docs/radio.md).
    ``quiet_after``: SIGINT and SIGTERM stay ignored once the outputs are written (``picket run``
    prints its last lines then). ConfigError (nothing started) for bad ``place``/``listen``."""
    sc, resolve_draws = _prepare(scenario_path, seed, connect, listen, place, tls, replay_faults)
    radio_plane.check_radio(radio_listen, sc.runtime, sc.n_robots)
    place = place or {}
    rid = run_id or make_run_id(sc)
    run_dir = _make_run_dir(out, rid, sc)
    live = _live(run_dir, telemetry, viewer, serve, viewer_url, quiet)
    grpc_url = live.grpc_url

    lease_ms = int(round(sc.runtime.lease * 1000))
    signed = bool(sc.runtime.signing)
    auth = bool(sc.runtime.auth) and not connect  # an external router is its operator's to secure
    run_key = runinfo.create_key(run_dir) if signed or auth else None
    table = nodes.sysid_table(sc.n_robots, len(sc.intruders))
    names = list(table.values())
    rsession, endpoints, widened = router.open_router(
        connect, listen, place, lease_ms, run_dir,
        (access.dictionary(run_key, names), access.acl(rid, names)) if auth and run_key is not None else None, tls)
    radio_session, radio = radio_plane.open_radio_plane(sc, rid, radio_listen, lease_ms, run_dir,
                                                        run_key if auth else None, rsession)
    RunInfo(rid, endpoints, telemetry, grpc_url, signed, auth, radio).write(run_dir)
    # the world asks for kills (fault timeline, `picket fault ... kill`) on the ctl key
    kills, ctl_sub = router.watch_kills(rsession, rid, run_key if signed else None)

    children: list[Child] = []
    status, code, reason = "finished", exits.OK, "finished"
    t0 = time.monotonic()
    signals = Signals()
    spawn = Spawner(widened)
    cpu_spawned: float | None = None
    try:
        start_all(children, sc, run_dir, place, spawn)
        cpu_spawned = usage()["cpu_s"]  # the launcher's CPU from here on is mostly the router's
        if not quiet:
            print(f"picket: run {rid}: {len(children)} processes "
                  f"(world + {sc.n_robots} robots + {len(sc.intruders)} intruders)", file=sys.stderr)
        status, code, reason = supervise(children, kills, table, sc, spawn, run_dir, quiet, timeout, t0)
        signals.shutdown = True
        if code != exits.OK and connect and not reaches_router(rsession):
            reason = f"the external router {', '.join(connect)} went away; then {reason}"
        # after a normal end the agents get STOP; after the world's death they stop on their own
        # (its liveliness token goes): WORLD_LOST_GRACE s before the SIGTERM
        world_died = children[0].exit_code not in (None, 0)
        stop_all(children, spawn.pgid, graceful=10.0 if code == exits.OK else WORLD_LOST_GRACE if world_died else 0.0)
    except Interrupted as e:
        status, code = "interrupted", exits.INTERRUPTED
        reason = f"interrupted by {signal.Signals(e.signum).name}"
        stop_all(children, spawn.pgid, graceful=0.0)
    finally:
        signals.shutdown = True
        router.close(rsession, ctl_sub, radio_session)
        runinfo.remove_key(run_dir)
    try:
        summary = summarise(run_dir, sc, rid, children, status, code, reason, time.monotonic() - t0,
                             cpu_spawned, resolve_draws)
    finally:
        signals.restore(quiet_after)
    if live.proc is not None and not serve and not quiet:
        print("picket: the viewer stays open; close it when done", file=sys.stderr)
    return RunOutcome(summary["exit_code"], run_dir, summary["reason"], summary, live)


def _prepare(scenario_path: str | Path, seed: int | None, connect: tuple[str, ...], listen: tuple[str, ...],
             place: dict[str, list[str]] | None, tls: tuple[str, str, str] | None,
             replay_faults: str | Path | None) -> tuple[Any, list[str]]:
    """The checked and resolved scenario (with replayed injections) and what the seed drew to
    resolve it; ConfigError on bad input, before anything is made."""
    sc0 = validate_file(scenario_path)
    if seed is not None:
        check_seed(seed, "--seed")
    if listen and connect:
        raise ConfigError("", "--listen cannot be used with --router (the run either hosts its "
                          "router or uses an external one)")
    check_place(place, sc0)
    router.check_tls(listen, tls)
    if replay_faults is not None:
        replayed = fault_cli.replayed_faults(replay_faults)
        # ScenarioSpec is a Protocol (no __dataclass_fields__) over the kinds' frozen dataclasses
        sc0 = dataclasses.replace(sc0, faults=sc0.faults + replayed)  # type: ignore[type-var]
        if any(f.source == "trace" for f in replayed):
            sc0 = fault_cli.waiting_for_every_batch(sc0)
    rng.reset_drawn()
    sc = resolve(sc0, seed, Path(scenario_path).parent)
    return sc, rng.drawn()  # what the seed drew for the starts (the nodes report theirs)


def _live(run_dir: Path, telemetry: bool, viewer: bool, serve: bool, viewer_url: str | None, quiet: bool) -> Live:
    """The run's live sink (launch_scripts/run/viewer.py), and one line when it cannot be had."""
    if not telemetry or not (viewer or serve or viewer_url):
        return Live()

    live = open_live(viewer, serve, viewer_url, run_dir / runinfo.LOGS / "viewer.log")
    if live.note and not quiet:
        print(f"picket: live viewing off: {live.note}; recording to {run_dir / 'recording.rrd'}", file=sys.stderr)
    if live.web_url and not quiet:
        print(f"picket: web viewer at {live.web_url}", file=sys.stderr)
    return live

