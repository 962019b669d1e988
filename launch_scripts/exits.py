"""The exit codes of every ``picket`` command and of the processes it runs for itself (the
in-process engine, a sweep's warm worker), in one table.

A run's processes have codes of their own (agents/process.py, world/process.py: 3 a failed
start-up, 4 a robot that lost its world); the launcher reports them in summary.json and exits
with FAILED.
"""

from __future__ import annotations

#: the command did what it was asked (a run finished; a check found nothing)
OK = 0
#: it ran and failed: a crashed process or a timeout, a re-run whose digest differs, a fault the
#: world rejected or never acknowledged
FAILED = 1
#: bad input, found before anything ran: one line ``picket: error: ...`` on stderr (argparse's
#: usage error has the same code)
BAD_INPUT = 2
#: stopped by Ctrl-C (128 + SIGINT); a sweep so stopped resumes where it was
INTERRUPTED = 130
#: stopped by SIGTERM (128 + SIGTERM) where the command tidies up first (the radio lab's study)
TERMINATED = 143
