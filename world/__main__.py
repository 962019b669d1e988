import sys

from picket.proc import die_with_parent

die_with_parent()

from world.process import main  # noqa: E402

sys.exit(main())
