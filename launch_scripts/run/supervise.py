"""The processes of one run, as the launcher (launch_scripts/run/launcher.py) starts and watches
them: the world and one process per robot and intruder, all in one process group; the crash
policy (``runtime.on_robot_crash``) applied to an agent that dies; the signals that stop a run;
and the end, every process stopped (gracefully, then SIGTERM, then SIGKILL)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from comms.session import RUNTIME_ENV
from launch_scripts import exits
from launch_scripts.run.progress import RunProgress
from picket import nodes, runinfo
from picket.contracts import ScenarioSpec
from picket.proc import PARENT_ENV


@dataclass
class Child:
    node: str
    argv: list[str]
    proc: subprocess.Popen[bytes]
    log: Path
    exit_code: int | None = None
    t_exit: float | None = None
    killed: bool = False  # ended on purpose by a kill fault
    crashes: list[int] = field(default_factory=list)  # exit codes of processes of this node that died
    restarts: int = 0
    handled: bool = False  # its death was dealt with by the crash policy
    prefix: list[str] = field(default_factory=list)  # --place: the command put before python


class Interrupted(Exception):
    def __init__(self, signum: int):
        self.signum = signum


class Signals:
    """SIGINT and SIGTERM during a run: the first stops it (raises Interrupted); one during the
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
            raise Interrupted(signum)
        if not self._told:
            self._told = True
            print(f"\npicket: {signal.Signals(signum).name} while writing the run's outputs: finishing "
                  "them first (kill -9 to abandon; `picket repair` then completes them)", file=sys.stderr)

    def restore(self, ignore: bool = False) -> None:
        """The old handlers back, or (``ignore``) both signals ignored from now on."""
        for s, h in self._old.items():
            signal.signal(s, signal.SIG_IGN if ignore else h)


class Spawner:
    """Starts the run's processes, all in one process group (the first one's), each with its log
    as stdout and stderr. ``widened``: the launcher widened its own Zenoh runtime for placed nodes,
    a setting the children must not inherit."""

    def __init__(self, widened: bool) -> None:
        env = dict(os.environ)
        if widened:
            env.pop(RUNTIME_ENV, None)  # the router's setting, not the children's
        env[PARENT_ENV] = str(os.getpid())
        env.setdefault("PYTHONUNBUFFERED", "1")
        self.env, self.pgid = env, 0

    def __call__(self, argv: list[str], log: Path, mode: str = "wb") -> subprocess.Popen[bytes]:
        with open(log, mode) as lf:
            p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=lf, stderr=subprocess.STDOUT,
                                 env=self.env, process_group=self.pgid, close_fds=True)
        if self.pgid == 0:
            self.pgid = p.pid
        return p


def start_all(children: list[Child], sc: Any, run_dir: Path, place: dict[str, list[str]], spawn: Spawner) -> None:
    """Every node's process, the world first, each logging to logs/<node>.log."""
    for name, argv in _specs(sc, run_dir, place):
        log = run_dir / runinfo.LOGS / f"{name}.log"
        children.append(Child(name, argv, spawn(argv, log), log, prefix=place.get(name, [])))


def supervise(children: list[Child], kills: Any, table: dict[int, str], sc: ScenarioSpec, spawn: Any,
               run_dir: Path, quiet: bool, timeout: float | None, t0: float) -> tuple[str, int, str]:
    """Watch the run's processes every 20 ms until the world ends, a death fails the run or
    ``timeout`` passes: end the ones the world asks to kill, apply the crash policy, print the
    progress. Returns (status, exit code, reason)."""
    world = children[0]
    by_node = {ch.node: ch for ch in children}
    progress = RunProgress(run_dir, quiet)
    status, code, reason = "finished", exits.OK, "finished"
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
                status, code = "failed", exits.FAILED
                reason = f"world exited with code {world.exit_code} (see {world.log})"
            break
        died = any(c.exit_code not in (None, 0) and not c.handled for c in children[1:])
        started = not died or runinfo.read_progress(run_dir) is not None  # the world writes it at tick 0
        bad = _crashed(children[1:], sc.runtime.on_robot_crash, sc.runtime.max_restarts, spawn, quiet, started)
        if bad is not None:
            status, code = "failed", exits.FAILED
            reason = f"{bad.node} exited with code {bad.exit_code}{'' if started else ' before the run started'} " \
                     f"(see {bad.log})"
            break
        if timeout is not None and time.monotonic() - t0 > timeout:
            status, code, reason = "timeout", exits.FAILED, f"run exceeded --timeout {timeout} s"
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


def stop_all(children: list[Child], pgid: int, graceful: float) -> None:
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
