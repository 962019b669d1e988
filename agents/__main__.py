import sys

from picket.proc import die_with_parent

die_with_parent()

from agents.process import main  # noqa: E402
from comms.telemetry import exit_if_stuck  # noqa: E402

sys.exit(exit_if_stuck(main()))
