"""A Dask cluster on SLURM or PBS for ``picket sweep --cluster`` and ``picket falsify --cluster``
(docs/cluster.md, "HPC"). Run it on the login node, inside tmux or screen; it keeps the scheduler
up and ``--jobs`` worker jobs queued, and prints the address to give picket.

    python docs/examples/hpc_cluster.py --system slurm --jobs 8 --cores 32 --memory 64GB \\
        --walltime 04:00:00 --queue normal [--host IP] [--dry-run]

Each worker job is one node: one ``dask worker`` with a thread per core and ``procs`` for its
cores (launch_scripts/sweep/cluster.py: PROCS_PER_CORE per core), started from this venv's Python,
with ``$TMPDIR`` on the node's local disk for the rows' scratch directories. ``--dry-run``
prints the job script and submits nothing.
"""

from __future__ import annotations

import argparse
import sys
import threading

import dask
import dask_jobqueue

from launch_scripts.sweep.cluster import PROCS_PER_CORE, RESOURCE


def cluster(system: str, cores: int, memory: str, walltime: str, queue: str | None, host: str | None):
    dask.config.set({"distributed.scheduler.allowed-failures": 0})  # picket counts the retries
    cls, tmp = {"slurm": (dask_jobqueue.SLURMCluster, "${SLURM_TMPDIR:-/tmp}"),
                "pbs": (dask_jobqueue.PBSCluster, "${TMPDIR:-/tmp}")}[system]
    return cls(cores=cores, processes=1, memory=memory, walltime=walltime, queue=queue,
               job_name="picket-worker", python=sys.executable,
               worker_extra_args=["--resources", f"{RESOURCE}={PROCS_PER_CORE * cores}"],
               job_script_prologue=[f"export TMPDIR={tmp}"],
               scheduler_options={"host": host} if host else {})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system", choices=["slurm", "pbs"], required=True)
    ap.add_argument("--jobs", type=int, default=4, help="worker jobs (nodes) to keep queued")
    ap.add_argument("--cores", type=int, default=32)
    ap.add_argument("--memory", default="64GB")
    ap.add_argument("--walltime", default="04:00:00")
    ap.add_argument("--queue", default=None)
    ap.add_argument("--host", default=None, help="the scheduler's address, one the compute nodes reach")
    ap.add_argument("--dry-run", action="store_true", help="print the worker job script, submit nothing")
    a = ap.parse_args()
    c = cluster(a.system, a.cores, a.memory, a.walltime, a.queue, a.host)
    try:
        if a.dry_run:
            print(c.job_script())
            return 0
        c.scale(jobs=a.jobs)
        print(f"picket: cluster up: picket sweep EXPERIMENT --cluster {c.scheduler_address}", flush=True)
        threading.Event().wait()  # until Ctrl-C
    except KeyboardInterrupt:
        pass
    finally:
        c.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
