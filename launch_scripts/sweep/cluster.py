"""Sweep rows and falsification candidates on a Dask distributed cluster (the only module that
imports Dask; the worker's side of a row is launch_scripts/sweep/remote.py).

    picket sweep EXPERIMENT --cluster tcp://HOST:8786     a running scheduler and its workers
    picket sweep EXPERIMENT --cluster local:N             a LocalCluster of N worker processes here
    picket falsify SCENARIO ... --cluster ADDRESS         a generation's candidates at a time

Rules the driver keeps whatever the cluster does:

- **Nothing lost, nothing doubled.** A row is written by the driver only (its run directory,
  unpacked atomically, with identity.json: the row's identity hash); a finished row is never
  submitted again, so a resumed sweep, with or without ``--cluster``, runs only what is missing.
- **Retries.** A row whose worker dies while running it is submitted again (another worker, or
  the dead one's replacement); one whose workers died twice, or that raised twice, is recorded
  as failed with the reason. The driver counts the deaths itself: the local cluster's scheduler
  runs with ``distributed.scheduler.allowed-failures = 0`` (a death ends the task at once), and
  a remote scheduler should too (docs/cluster.md); the driver says so when it does not.
- **Resources.** Each row asks for ``procs`` (:func:`demand`): the processes it runs at once. A
  worker offers what its share of a host carries (``--resources procs=N``; ``local:N`` gives each
  worker ``cores × PROCS_PER_CORE / N``), so the scheduler never places more rows on a host than
  its cores carry.
- **Same picket.** Every worker must run the driver's build and dialect: checked when the driver
  connects (one line, exit 2) and again by each row on the worker (a worker that joins later).
"""

from __future__ import annotations

import logging
import math
import os
import socket
import sys
import uuid
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import CancelledError
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from launch_scripts.run.launcher import validate_file
from launch_scripts.sweep import remote
from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import Task, build_id, dialect_id
from launch_scripts.sweep.rows import Done, RowSpec, reused
from launch_scripts.sweep.workers import Stop
from picket.config import ConfigError

FORMS = "tcp://HOST:PORT (a running Dask scheduler) or local:N (N worker processes on this machine)"
#: lock-step processes a core carries at once within the Zenoh lease (docs/cluster.md, "Resources"):
#: an in-process row, CPU-bound, asks for a whole core's worth
PROCS_PER_CORE = int(os.environ.get("PICKET_PROCS_PER_CORE", "4"))
RESOURCE = "procs"
CONNECT_S = 5.0  # s: a scheduler that does not answer within this is an error
WORKERS_S = 60.0  # s: a cluster that has no worker after this is an error
KILLED_REASON = "its worker died twice while running it (Dask KilledWorker)"
DEATHS = 2  # worker deaths that fail a row


def parse(address: str) -> tuple[str, Any]:
    """``("local", N)`` or ``("tcp", (host, port))``; ConfigError naming ``--cluster`` otherwise."""
    a = address.strip()
    if a.startswith("local:"):
        n = a[len("local:"):]
        if not n.isdigit() or not 1 <= int(n) <= 256:
            raise ConfigError("--cluster", f"local:N wants N workers in 1..256, not {a!r}")
        return "local", int(n)
    if a.startswith("tcp://"):
        host, sep, port = a[len("tcp://"):].rpartition(":")
        if sep and host and port.isdigit() and 0 < int(port) < 65536:
            return "tcp", (host.strip("[]"), int(port))
    raise ConfigError("--cluster", f"wants {FORMS}, not {address!r}")


def demand(spec: RowSpec, nodes: int, most: float) -> float:
    """``procs`` a row asks for: an in-process row a core (PROCS_PER_CORE), a processes row one
    per process it starts (the world, the launcher with its router, and ``nodes`` robots and
    intruders). Never more than ``most``, the largest worker's offer (such a row runs alone there)."""
    want = PROCS_PER_CORE if spec.engine == "inprocess" else 2 + nodes
    return float(min(want, most)) if most > 0 else float(want)


def _probe(host: str, port: int) -> None:
    """ConfigError at once when nothing listens at host:port (no 30-s connect timeout)."""
    try:
        socket.create_connection((host, port), timeout=CONNECT_S).close()
    except OSError as e:
        raise ConfigError("--cluster", f"no Dask scheduler at tcp://{host}:{port}: "
                          f"{e.strerror or e.__class__.__name__}") from None


def _local(n: int) -> Any:
    import dask  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)
    from distributed import LocalCluster  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

    dask.config.set({"distributed.scheduler.allowed-failures": 0})  # the driver retries (ClusterRows)
    offer = max(1, math.floor((os.cpu_count() or 1) * PROCS_PER_CORE / n))
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address="127.0.0.1:0", resources={RESOURCE: offer}, silence_logs=logging.ERROR)


def _checked(fn: Callable[..., Any], expect: tuple[str, str], *args: Any) -> Any:
    """On a worker: ``fn(*args)`` once the worker's picket is the driver's."""
    remote.check(expect)
    return fn(*args)


def _row(job: remote.RowJob) -> dict[str, Any]:
    from distributed import get_worker  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

    out = remote.run_row(job)
    out["worker"] = str(get_worker().name)
    return out


class Cluster:
    """A connection to a cluster (and the cluster itself for ``local:N``), its workers checked."""

    def __init__(self, address: str):
        from distributed import Client  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

        self.address = address
        form, arg = parse(address)
        self.local = _local(arg) if form == "local" else None
        if self.local is None:
            _probe(*arg)
        try:
            self.client = Client(self.local if self.local is not None else address, timeout=CONNECT_S)
        except (OSError, TimeoutError) as e:
            self.close()
            raise ConfigError("--cluster", f"cannot connect to the Dask scheduler at {address}: {e}") from None
        self.expect = (build_id(), dialect_id())
        self.token = uuid.uuid4().hex
        try:
            self.check()
        except BaseException:
            self.close()
            raise

    def check(self) -> None:
        """ConfigError (one line) unless every worker runs the driver's build and dialect."""
        try:
            self.client.wait_for_workers(1, timeout=WORKERS_S)
            ids_of = self.client.run(remote.identity)
        except TimeoutError:
            raise ConfigError("--cluster", f"the scheduler at {self.address} has no worker "
                              f"(waited {WORKERS_S:.0f} s)") from None
        except Exception as e:  # a worker without picket (ModuleNotFoundError), or one that died
            raise ConfigError("--cluster", f"a worker cannot run picket: {type(e).__name__}: {e}") from None
        for w, ids in sorted(ids_of.items()):
            line = remote.mismatch(w, ids, self.expect)
            if line:
                raise ConfigError("--cluster", line)

    def workers(self) -> dict[str, tuple[int, float]]:
        """Each worker's threads and ``procs`` resource (0 when it declares none), now."""
        ws = self.client.scheduler_info(n_workers=-1)["workers"]
        return {a: (int(w.get("nthreads", 1)), float((w.get("resources") or {}).get(RESOURCE, 0)))
                for a, w in ws.items()}

    def offers(self) -> dict[str, float]:
        """Each worker's ``procs`` resource (0 when it declares none)."""
        return {a: offer for a, (_, offer) in self.workers().items()}

    @property
    def dashboard(self) -> str | None:
        svc = self.client.scheduler_info().get("services") or {}
        return self.client.dashboard_link if "dashboard" in svc else None

    def describe(self) -> str:
        off = self.offers()
        line = (f"picket: cluster {self.address}: {len(off)} workers, {sum(off.values()):g} {RESOURCE} "
                f"(picket {self.expect[0]})")

        def allowed_failures(dask_scheduler: Any = None) -> int:  # by value: the scheduler needs no picket
            import dask  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

            return int(dask.config.get("distributed.scheduler.allowed-failures"))

        try:
            fails = self.client.run_on_scheduler(allowed_failures)
        except Exception:
            fails = 0  # a scheduler that will not run code: nothing to say about its retries
        if fails != 0:
            line += (f"; note: the scheduler itself reruns a row up to {fails} times when its worker dies "
                     f"(allowed-failures), and picket retries on top (docs/cluster.md)")
        dash = self.dashboard
        return line + (f"; dashboard {dash}" if dash else "")

    def map(self, fn: Callable[..., Any], args: list[Any]) -> list[Any]:
        """``[fn(a) for a in args]`` on the workers, in order (falsify: one generation)."""
        from distributed import KilledWorker  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

        def submit(a: Any) -> Any:
            return self.client.submit(_checked, fn, self.expect, a, pure=False, retries=1)

        futs = [submit(a) for a in args]
        out = []
        try:
            for a, f in zip(args, futs):
                try:
                    out.append(f.result())
                except KilledWorker:  # its worker died while running it: once more (DEATHS)
                    out.append(submit(a).result())
        except remote.Mismatch as e:
            raise ConfigError("--cluster", str(e)) from None
        return out

    def rows(self, spec: RowSpec, sd: Path) -> ClusterRows:
        return ClusterRows(self, spec, sd)

    def close(self) -> None:
        c = getattr(self, "client", None)
        if c is not None:
            c.close(timeout=10)
        if self.local is not None:
            self.local.close(timeout=10)


@contextmanager
def connected(address: str | None, quiet: bool = False) -> Iterator[Cluster | None]:
    """The cluster at ``address`` (its line printed unless ``quiet``), closed afterwards; None
    for no address (the caller's local pool)."""
    if address is None:
        yield None
        return
    cl = Cluster(address)
    try:
        if not quiet:
            print(cl.describe(), file=sys.stderr, flush=True)
        yield cl
    finally:
        cl.close()


@dataclass
class ClusterRows:
    """The sweep's rows on a cluster: the same ``run(tasks)`` / ``stop()`` / ``close()`` as the
    local pool (launch_scripts/sweep/runner.py: ``LocalPool``)."""

    cl: Cluster
    spec: RowSpec
    sd: Path
    interrupted: bool = False
    futs: dict[Any, Task] = field(default_factory=dict)
    waiting: list[Task] = field(default_factory=list)
    deaths: Counter[int] = field(default_factory=Counter)  # task index -> its workers that died running it

    def _prepare(self, todo: list[Task]) -> None:
        """Each row's job and ``procs``; ``self.want``, the most any row asks for."""
        most = max(self.cl.offers().values(), default=0.0)
        nodes: dict[str, int] = {}
        self.jobs: dict[int, tuple[remote.RowJob, dict[str, float] | None]] = {}
        for t in todo:
            cfg = self.sd / "cfg" / f"{t.cfg_key}.json"
            if t.cfg_key not in nodes:
                sc = validate_file(cfg)
                nodes[t.cfg_key] = sc.n_robots + len(sc.intruders)
            res = {RESOURCE: demand(self.spec, nodes[t.cfg_key], most)} if most > 0 else None
            self.jobs[t.index] = (remote.RowJob(t, self.spec, cfg.read_text(), self.cl.expect, self.cl.token), res)
        self.want = max((r[RESOURCE] for _, r in self.jobs.values() if r), default=0.0)

    def slots(self) -> int:
        """Rows the workers can run at once now: per worker its threads, or fewer when its
        ``procs`` carry fewer of the largest row. The driver keeps no more than this submitted,
        so a row is not queued behind another on a worker, and a worker's death ends only the
        row it was running."""
        n = 0
        for threads, offer in self.cl.workers().values():
            n += min(threads, int(offer // self.want) if self.want > 0 and offer else 1 << 30)
        return max(1, n)

    def _submit(self, t: Task) -> Any:
        job, res = self.jobs[t.index]
        key = f"picket-row-{t.run_id}-{self.cl.token[:8]}-{self.deaths[t.index]}"
        return self.cl.client.submit(_row, job, key=key, resources=res, retries=1, pure=False)

    def run(self, tasks: list[Task]) -> Iterator[Done]:
        from distributed import as_completed  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

        todo = []
        for t in tasks:
            row = reused(t, self.spec, self.sd)
            if row is None:
                todo.append(t)
            else:
                yield Done(t, row, -1.0, "", 0.0, 0.0)
        self._prepare(todo)
        self.waiting, self.futs = list(reversed(todo)), {}
        ac = as_completed()
        while self.waiting or self.futs:
            while self.waiting and len(self.futs) < self.slots():
                t = self.waiting.pop()
                f = self._submit(t)
                self.futs[f] = t
                ac.add(f)
            f = next(ac)
            yield from self._done(self.futs.pop(f), f)

    def _done(self, t: Task, f: Any) -> Iterator[Done]:
        from distributed import KilledWorker  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

        try:
            res = f.result()
        except remote.Mismatch as e:
            raise ConfigError("--cluster", str(e)) from None
        except (Stop, CancelledError):  # the driver stopped it, or the scheduler lost it: resume redoes it
            self.interrupted = True
            return
        except KilledWorker:  # its worker died while running it: once more, elsewhere, then failed
            self.deaths[t.index] += 1
            if self.deaths[t.index] < DEATHS:
                self.waiting.append(t)
                return
            yield self._failed(t, KILLED_REASON)
            return
        except Exception as e:  # the row raised twice
            yield self._failed(t, _reason(e))
            return
        remote.unpack(res["tar"], self.sd / "runs" / t.run_id)
        yield Done(t, res["row"], res["wall"], res["worker"], res["started"], res["ended"])

    def _failed(self, t: Task, reason: str) -> Done:
        """A row that never finished on any worker: failed, with ``reason``, and no run timed."""
        return Done(t, T.row_from_summary(t, self.spec.kind, None, "failed", reason), -1.0, "", 0.0, 0.0)

    def stop(self) -> None:
        """Ctrl-C: cancel what has not started, and stop this sweep's running rows on every worker."""
        futs = list(self.futs)
        try:
            self.cl.client.cancel(futs)
            self.cl.client.run(remote.stop_rows, self.cl.token, wait=True)
        except Exception:  # a worker that is gone has nothing left to stop
            pass
        from distributed import wait  # noqa: PLC0415 - Dask: only with --cluster (~1 s of imports)

        try:
            wait(futs, timeout=30)  # the running rows end as interrupted ones (Stop) do
        except Exception:
            pass

    def close(self) -> None:
        pass


def _reason(e: BaseException) -> str:
    first = (str(e).strip().splitlines() or [""])[0]
    return f"{type(e).__name__}: {first}"[:200]
