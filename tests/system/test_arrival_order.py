"""A robot's run does not depend on the order its teammates' batches arrive in (agents/peers.py:
PeerInbox.settle). Processes receive in arrival order, which is timing; the in-process engine in
sender order. Here the engine delivers each tick's batches in the reverse order, all after the
robot's observation, as processes on a busy machine may; the run must not change.

Found by tests/system/test_radio_lab.py: a real radio run and its replay gave one digest, the in-process
engine another. Under load the processes took two teammates' TEAM_CELLS records of a third robot
(the same age, different cells) in the other order, and "the newest record wins" kept the other
cell; the joint action of the next epoch differed."""

from __future__ import annotations

import dataclasses
import hashlib
import queue
import re
from pathlib import Path

import pytest
from conftest import SCENARIOS, write_trace

DROP = '\n[[faults]]\nkind = "drop"\np = 0.3\nstart = 1.0\nend = 1000.0\n'

#: one scenario a kind and law family (tests/system/test_review.py's), s of it, with injected loss
VARIANTS = {"intercept": ("eps_faults", 8.0), "siege": ("siege_pair", 4.0), "igd": ("igd_k1", 20.0),
            "nav": ("nav_counterexample_pesa", 8.0), "vff": ("vff_swarm", 4.0)}


def _run(sc, reverse: bool) -> dict:
    """The in-process run of ``sc``; ``reverse``: every robot gets its tick's batches in the
    reverse of the engine's order (sender order), after its observation."""
    from launch_scripts.run import engine

    plain = engine._Bus.drain
    held: dict[int, list] = {}

    def drain(lk):
        items = []
        while True:
            try:
                items.append(lk._inbox.get_nowait())
            except queue.Empty:
                break
        nbr = [x for x in items if "/nbr/" in x[0]]
        rest = [x for x in items if "/nbr/" not in x[0]]
        if any("/obs/" in x[0] for x in rest):  # the tick's first drain: hold its batches back
            held[id(lk)], nbr = nbr, []
        else:
            nbr = (held.pop(id(lk), []) + nbr)[::-1]
        for x in rest + nbr:
            lk._inbox.put(x)
        return plain(lk)

    if reverse:
        engine._Bus.drain = staticmethod(drain)
    try:
        return engine.run_inprocess(sc)
    finally:
        engine._Bus.drain = staticmethod(plain)


def _scenario(name: str, duration: float, extra: str = "", faults: tuple = ()):
    import tomllib

    from picket.scenarios.load import parse, resolve

    text = re.sub(r"(?m)^duration\s*=.*$", f"duration = {duration}", (SCENARIOS / f"{name}.toml").read_text(), count=1)
    sc = parse(tomllib.loads(text + extra), SCENARIOS)
    return resolve(dataclasses.replace(sc, faults=sc.faults + faults), None, SCENARIOS)


@pytest.mark.parametrize("kind", sorted(VARIANTS))
def test_the_order_of_arrivals_does_not_change_a_run(kind):
    sc = _scenario(*VARIANTS[kind], DROP)
    a, b = _run(sc, False), _run(sc, True)
    assert sum(c["dropped"].get("drop", 0) for lk in a["links"].values() for c in lk["links_in"].values()) > 0
    assert (a["digest"], a["events"]) == (b["digest"], b["events"])


def test_igd_with_a_radio_trace_whose_records_tie(tmp_path: Path):
    """IGD k = 1 with a replayed trace (loss 0.3 a directed link and tick, from a hash): in the
    reverse order, before settle, r3 kept another cell for r4 at epoch 220 and the run changed
    (digest 6e75a80b7548… in sender order, f2c9c2ac74b1… reversed)."""
    from launch_scripts.run.fault_cli import replayed_faults

    ev = tmp_path / "trace.jsonl"
    write_trace(ev, [(t, j, r) for t in range(22, 400) for r in range(1, 7) for j in range(1, 7)
                     if j != r and hashlib.sha256(f"e {t} {j} {r}".encode()).digest()[0] < 76])
    lab = '\n[runtime]\nstop_when_done = false\nneighbour_deadline = 0.1\n' \
          '[[faults]]\nkind = "drop"\np = 0.0\nstart = 1.0\nend = 1.05\n' \
          '[[faults]]\nkind = "drop"\np = 0.0\nstart = 3.0\nend = 3.05\n'
    sc = _scenario("igd_k1", 20.0, lab, replayed_faults(ev))
    a, b = _run(sc, False), _run(sc, True)
    assert a["links"]["r1"]["links_in"]["r2"]["dropped"]["trace"] > 0
    assert a["digest"][:12] == "6e75a80b7548" and b["digest"] == a["digest"]
