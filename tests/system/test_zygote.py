"""The warm worker's fork hand-off (launch_scripts/run/zygote.py): once it names a run's pid, a
SIGINT to that pid's process group is the run's Ctrl-C, however early it comes."""

from __future__ import annotations

import os
import signal

from conftest import ROOT

from launch_scripts.sweep.workers import Zygote

SCENARIO = ROOT / "scenarios" / "igd_k0.toml"


def test_a_sigint_the_moment_a_forked_run_is_named_interrupts_it(tmp_path):
    z = Zygote(tmp_path)
    try:
        codes = []
        for i in range(20):
            rd = tmp_path / f"r{i}"
            rd.mkdir()
            pid = z.start([str(SCENARIO), "--seed", str(i), "--out", str(rd), "--run-id", "x"], rd / "engine.stderr")
            os.killpg(pid, signal.SIGINT)  # what the sweep's stop does; the group must exist already
            codes.append(z.wait(60))
        assert codes == [130] * 20
    finally:
        os.killpg(z.p.pid, signal.SIGKILL)  # the zygote's group; its runs die with it (PDEATHSIG)
        z.p.wait(10)
