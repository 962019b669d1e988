"""One run of a scenario, and what serves it.

``launcher`` (validate, start and supervise one process per node) with ``supervise`` (the
processes: spawning, the crash policy, stopping), ``router`` and ``radio_plane`` (the run's Zenoh
routers), ``viewer`` (live viewing), ``progress`` (the progress line), ``summary`` (summary.json),
``repair`` (a run whose launcher died), ``review`` (recordings in Rerun), ``fault_cli`` (``picket
fault``), ``runref`` and ``outdir`` (what the command line names), ``engine`` (the in-process
engine) and ``zygote`` (its warm worker for sweeps).
"""
