"""The launcher and supervisor of one run.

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
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from comms import access, keys
from comms.session import reaches_router
from launch_scripts import fault_cli, radio_plane, router
from launch_scripts.outdir import writable_dir
from launch_scripts.progress import RunProgress
from launch_scripts.summary import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, summarise
from launch_scripts.viewer import Live
from picket import kinds, nodes, runinfo
from picket.config import ConfigError
from picket.contracts import ScenarioSpec
from picket.proc import PARENT_ENV, usage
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
    from agents.process import make_node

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
    import tempfile

    fd, tmp = tempfile.mkstemp(prefix="picket-scenario-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
        return validate_file(tmp)
    finally:
        os.unlink(tmp)


def parse_place(items: "list[str] | tuple[str, ...]") -> dict[str, list[str]]:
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
class Child:
    node: str
    argv: list[str]
    proc: subprocess.Popen
    log: Path
    exit_code: int | None = None
    t_exit: float | None = None
    killed: bool = False  # ended on purpose by a kill fault
    crashes: list[int] = field(default_factory=list)  # exit codes of processes of this node that died
    restarts: int = 0
    handled: bool = False  # its death was dealt with by the crash policy
    prefix: list[str] = field(default_factory=list)  # --place: the command put before python


@dataclass
class RunOutcome:
    code: int
    run_dir: Path
    reason: str
    summary: dict[str, Any] = field(default_factory=dict)
    live: Live = field(default_factory=Live)  # the live viewer / web server of the run, if any


class _Interrupted(Exception):
    def __init__(self, signum: int):
        self.signum = signum


class _Signals:
    """SIGINT and SIGTERM during a run: the first stops it (raises _Interrupted); one during the
    shutdown (``shutdown`` set: stopping the processes, the summary, the merge of the recording)
    is noted and lets it finish — the outputs are what it is for."""

    def __init__(self) -> None:
        self.shutdown = self._told = False
        self._old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in self._old:
            signal.signal(s, self._on)

    def _on(self, signum: int, _f: Any) -> None:
        if not self.shutdown:
            self.shutdown = True
            raise _Interrupted(signum)
        if not self._told:
            self._told = True
            print(f"\npicket: {signal.Signals(signum).name} while writing the run's outputs: finishing "
                  "them first (kill -9 to abandon; `picket repair` then completes them)", file=sys.stderr)

    def restore(self, ignore: bool = False) -> None:
        """The old handlers back, or (``ignore``) both signals ignored from now on."""
        for s, h in self._old.items():
            signal.signal(s, signal.SIG_IGN if ignore else h)


class _Spawner:
    """Starts the run's processes, all in one process group (the first one's), each with its log
    as stdout and stderr. ``widened``: the launcher widened its own Zenoh runtime for placed nodes,
    a setting the children must not inherit."""

    def __init__(self, widened: bool) -> None:
        env = dict(os.environ)
        if widened:
            from comms.session import RUNTIME_ENV

            env.pop(RUNTIME_ENV, None)  # the router's setting, not the children's
        env[PARENT_ENV] = str(os.getpid())
        env.setdefault("PYTHONUNBUFFERED", "1")
        self.env, self.pgid = env, 0

    def __call__(self, argv: list[str], log: Path, mode: str = "wb") -> subprocess.Popen:
        with open(log, mode) as lf:
            p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=lf, stderr=subprocess.STDOUT,
                                 env=self.env, process_group=self.pgid, close_fds=True)
        if self.pgid == 0:
            self.pgid = p.pid
        return p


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
    ``tls``: (certificate, private key, CA) PEM files of a router listening on ``tls/`` endpoints;
    the children trust that CA only (docs/multihost.md).
    ``radio_listen``: the radio router's endpoints with ``runtime.radio = "separate"`` (docs/radio.md).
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
        (access.dictionary(run_key, names), access.acl(rid, names)) if auth else None, tls)
    radio_session, radio = radio_plane.open_radio_plane(sc, rid, radio_listen, lease_ms, run_dir, run_key if auth else None, rsession)
    RunInfo(rid, endpoints, telemetry, grpc_url, signed, auth, radio).write(run_dir)
    # the world asks for kills (fault timeline, `picket fault ... kill`) on the ctl key
    kills, ctl_sub = router.watch_kills(rsession, rid, run_key if signed else None)

    children: list[Child] = []
    status, code, reason = "finished", EXIT_OK, "finished"
    t0 = time.monotonic()
    signals = _Signals()
    spawn = _Spawner(widened)
    cpu_spawned: float | None = None
    try:
        _start(children, sc, run_dir, place, spawn)
        cpu_spawned = usage()["cpu_s"]  # the launcher's CPU from here on is mostly the router's
        if not quiet:
            print(f"picket: run {rid}: {len(children)} processes "
                  f"(world + {sc.n_robots} robots + {len(sc.intruders)} intruders)", file=sys.stderr)
        status, code, reason = _supervise(children, kills, table, sc, spawn, run_dir, quiet, timeout, t0)
        signals.shutdown = True
        if code != EXIT_OK and connect and not reaches_router(rsession):
            reason = f"the external router {', '.join(connect)} went away; then {reason}"
        # after a normal end the agents get STOP; after the world's death they stop on their own
        # (its liveliness token goes): WORLD_LOST_GRACE s before the SIGTERM
        world_died = children[0].exit_code not in (None, 0)
        _stop_all(children, spawn.pgid, graceful=10.0 if code == EXIT_OK else WORLD_LOST_GRACE if world_died else 0.0)
    except _Interrupted as e:
        status, code = "interrupted", EXIT_INTERRUPTED
        reason = f"interrupted by {signal.Signals(e.signum).name}"
        _stop_all(children, spawn.pgid, graceful=0.0)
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
    from picket import rng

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
        sc0 = dataclasses.replace(sc0, faults=sc0.faults + replayed)
        if any(f.source == "trace" for f in replayed):
            sc0 = fault_cli.waiting_for_every_batch(sc0)
    rng.reset_drawn()
    sc = resolve(sc0, seed, Path(scenario_path).parent)
    return sc, rng.drawn()  # what the seed drew for the starts (the nodes report theirs)


def _start(children: list[Child], sc: Any, run_dir: Path, place: dict[str, list[str]], spawn: "_Spawner") -> None:
    """Every node's process, the world first, each logging to logs/<node>.log."""
    for name, argv in _specs(sc, run_dir, place):
        log = run_dir / runinfo.LOGS / f"{name}.log"
        children.append(Child(name, argv, spawn(argv, log), log, prefix=place.get(name, [])))


def _supervise(children: list[Child], kills: Any, table: dict[int, str], sc: ScenarioSpec, spawn: Any,
               run_dir: Path, quiet: bool, timeout: float | None, t0: float) -> tuple[str, int, str]:
    """Watch the run's processes every 20 ms until the world ends, a death fails the run or
    ``timeout`` passes: end the ones the world asks to kill, apply the crash policy, print the
    progress. Returns (status, exit code, reason)."""
    world = children[0]
    by_node = {ch.node: ch for ch in children}
    progress = RunProgress(run_dir, quiet)
    status, code, reason = "finished", EXIT_OK, "finished"
    while True:
        progress.poll()
        while not kills.empty():
            ch = by_node.get(table.get(kills.get(), ""))
            if ch is not None and ch.proc.poll() is None:
                ch.killed = True
                ch.proc.kill()
        for ch in children:
            if ch.exit_code is None and ch.proc.poll() is not None:
                ch.exit_code = ch.proc.returncode
                ch.t_exit = time.monotonic()
        if world.exit_code is not None:
            if world.exit_code != 0:
                status, code = "failed", EXIT_FAILED
                reason = f"world exited with code {world.exit_code} (see {world.log})"
            break
        died = any(c.exit_code not in (None, 0) and not c.handled for c in children[1:])
        started = not died or runinfo.read_progress(run_dir) is not None  # the world writes it at tick 0
        bad = _crashed(children[1:], sc.runtime.on_robot_crash, sc.runtime.max_restarts, spawn, quiet, started)
        if bad is not None:
            status, code = "failed", EXIT_FAILED
            reason = f"{bad.node} exited with code {bad.exit_code}{'' if started else ' before the run started'} " \
                     f"(see {bad.log})"
            break
        if timeout is not None and time.monotonic() - t0 > timeout:
            status, code, reason = "timeout", EXIT_FAILED, f"run exceeded --timeout {timeout} s"
            break
        time.sleep(0.02)
    progress.end()
    return status, code, reason


def _specs(sc: ScenarioSpec, run_dir: Path, place: dict[str, list[str]]) -> list[tuple[str, list[str]]]:
    """(node, argv) of every process of the run, world first, each under its --place prefix."""
    specs = [("world", [sys.executable, "-m", "world", "--run-dir", str(run_dir)])]
    for i in range(1, sc.n_robots + 1):
        specs.append((nodes.robot(i), [sys.executable, "-m", "agents", "robot", "--run-dir",
                                       str(run_dir), "--node", nodes.robot(i)]))
    for j in range(1, len(sc.intruders) + 1):
        specs.append((nodes.intruder(j), [sys.executable, "-m", "agents", "intruder", "--run-dir",
                                          str(run_dir), "--node", nodes.intruder(j)]))
    return [(name, place.get(name, []) + argv) for name, argv in specs]


def _crashed(agents: list[Child], policy: str, max_restarts: int, spawn: Any, quiet: bool,
             started: bool = True) -> Child | None:
    """Apply ``runtime.on_robot_crash`` to the agents that died since the last look (not killed by
    a fault, not handled yet): a robot is restarted (``restart``, up to ``max_restarts``) or left
    out (``continue``, once the run has ``started``: before, the world would wait for it until its
    start-up timeout); returns the first death that fails the run (an intruder's, a robot's before
    the start unless it is restarted, or any under ``fail``), or None."""
    bad = None
    for c in agents:
        if c.exit_code in (None, 0) or c.killed or c.handled:
            continue
        restart = policy == "restart" and c.restarts < max_restarts
        if not c.node.startswith("r") or policy == "fail" or not (started or restart):
            bad = bad or c
            continue
        c.crashes.append(c.exit_code)
        c.handled = True
        if restart:
            c.restarts += 1
            if not quiet:
                print(f"picket: {c.node} died (exit {c.exit_code}); restarting it "
                      f"({c.restarts}/{max_restarts})", file=sys.stderr)
            with open(c.log, "ab") as lf:
                lf.write(f"\n--- picket: restart {c.restarts} after exit {c.exit_code} ---\n".encode())
            c.proc = spawn(c.argv, c.log, "ab")
            c.exit_code, c.t_exit, c.handled = None, None, False
        elif not quiet:
            print(f"picket: {c.node} died (exit {c.exit_code}); the run goes on without it", file=sys.stderr)
    return bad


def _live(run_dir: Path, telemetry: bool, viewer: bool, serve: bool, viewer_url: str | None, quiet: bool) -> Live:
    """The run's live sink (launch_scripts/viewer.py), and one line when it cannot be had."""
    if not telemetry or not (viewer or serve or viewer_url):
        return Live()
    from launch_scripts.viewer import open_live

    live = open_live(viewer, serve, viewer_url, run_dir / runinfo.LOGS / "viewer.log")
    if live.note and not quiet:
        print(f"picket: live viewing off: {live.note}; recording to {run_dir / 'recording.rrd'}", file=sys.stderr)
    if live.web_url and not quiet:
        print(f"picket: web viewer at {live.web_url}", file=sys.stderr)
    return live


def _stop_all(children: list[Child], pgid: int, graceful: float) -> None:
    """Wait up to ``graceful`` s for every child to end, then SIGTERM the group, then SIGKILL."""
    deadline = time.monotonic() + graceful
    while True:  # poll every 10 ms so each child's exit time is known to that
        now = time.monotonic()
        for ch in children:
            if ch.t_exit is None and ch.proc.poll() is not None:
                ch.exit_code, ch.t_exit = ch.proc.returncode, now
        if all(ch.t_exit is not None for ch in children) or now >= deadline:
            break  # (on t_exit, not poll(): a child that ends between the two checks keeps its time)
        time.sleep(0.01)
    if any(ch.proc.poll() is None for ch in children) and pgid:
        try:
            os.killpg(pgid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        deadline = time.monotonic() + 5.0
        for ch in children:
            try:
                ch.proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                continue
            if ch.t_exit is None:
                ch.exit_code, ch.t_exit = ch.proc.returncode, time.monotonic()
    if pgid:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    for ch in children:
        try:
            ch.proc.wait(2.0)
        except subprocess.TimeoutExpired:
            pass
        if ch.exit_code is None:
            ch.exit_code = ch.proc.returncode
