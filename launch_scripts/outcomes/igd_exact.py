"""The exact detection probability of an IGD scenario over the intruder's appearance time.

When the seed drives nothing but the appearance time U (uniform on [lo, hi), picket/scenarios/igd.py:
appear_window) — no fault draws, a fixed deployment — the robots follow one path whatever the seed
(they never sense the intruder), and the outcome is a function of the tick the intruder appears
at: the first tick a with a·dt + 1e-9 >= U (agents/igd/intruder.py, world/igd/sim.py: place). So

    P(detected) = Σ_a  |(max(lo, (a−1)·dt + 1e-9), min(hi, a·dt + 1e-9)]| / (hi − lo) · detected(a),

which this module computes exactly (up to the microsecond rounding of the observation time,
a set of measure below 1e-6 s): one in-process run records the robots' positions at every tick,
then for every a the world core (world/igd/sim.py: intruders_step) moves the intruder against them
from tick a with the intruder placed where its policy puts it (picket/corridor.py: least_risk_entry /
least_risk_cell, as the intruder node does) and moving as it would (its velocity quantised to
float32, as the wire does).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_table
from picket import rng
from picket.corridor import least_risk_cell, least_risk_entry
from picket.scenarios.igd import appear_window
from picket.scenarios.load import resolve
from world.igd.sim import IgdWorldCore


class NotExact(Exception):
    """The scenario's outcome is not a function of the appearance time alone (or not one that this
    module replays)."""


def _resolved(cfg: dict[str, Any], base_dir: Path | None) -> Any:
    return resolve(validate_table(cfg), None, base_dir)


def robot_path(sc: Any) -> tuple[list[np.ndarray], list[np.ndarray], list[str], dict[str, int]]:
    """The robots' positions (n, 2) and which of them have failed (n,) (killed: they no longer
    detect) at the start of every tick of the whole mission and at its end (the intruder kept out
    of it: the robots never sense it), the draws the run made, and the path's epochs: how many
    ended, and how many with two or more live robots on one cell (world/igd/sim.py)."""
    it = dataclasses.replace(sc.intruders[0], appear=math.inf)
    sc_r = dataclasses.replace(sc, intruders=(it,), runtime=dataclasses.replace(sc.runtime, stop_when_done=False))
    xs: list[np.ndarray] = []
    fails: list[np.ndarray] = []
    last: dict[str, Any] = {}

    def keep(world: Any) -> None:
        xs.append(world.core.xy.copy())
        fails.append(np.asarray(world.core.failed, bool).copy())
        last["world"] = world

    rng.reset_drawn()
    run_inprocess(sc_r, before_integrate=keep)
    core = last["world"].core
    xs.append(core.xy.copy())
    fails.append(np.asarray(core.failed, bool).copy())
    return xs, fails, rng.drawn(), {"epochs_ended": core.epochs_ended, "co_locations": core.co_locations}


def _outcome(sc: Any, a: int, xs: list[np.ndarray], fails: list[np.ndarray]) -> bool:
    """Whether the intruder appearing at tick ``a`` is detected: the world core from tick a on, the
    robots as they moved and failed (a killed robot detects nothing)."""
    spec = sc.intruders[0]
    core = IgdWorldCore(dataclasses.replace(sc, intruders=(dataclasses.replace(spec, appear=a * sc.dt),)))
    core.tick, core.xy = a, xs[a].copy()
    c = core.c
    if spec.kind == "crosser":
        entry = (least_risk_entry(c, xs[a]), 0.0)
        iv = np.asarray([[0.0, float(np.float32(spec.v))]])
    else:
        entry = tuple(c.centre(least_risk_cell(c, xs[a])))
        iv = np.zeros((1, 2))
    core.place(0, entry)
    while core.intr[0].status == "active" and core.tick + 1 < len(xs):
        core.failed = fails[core.tick].copy()
        core.intruders_step(iv, xs[core.tick], xs[core.tick + 1])  # the robots as they moved
        core.tick += 1
    return core.intr[0].status == "detected"


def exact_detection(cfg: dict[str, Any], base_dir: Path | None = None) -> dict[str, Any]:
    """{"exact": True, "p_detect", "ticks_evaluated", "window": [lo, hi], "a_lo", "outcomes"
    (one character per tick from a_lo: 1 detected, 0 not), "dt", "epochs_ended", "co_locations"
    (the robots' one path: epochs ended, and ended with two robots on one cell)} for a scenario table. Raises
    NotExact where the outcome is not a function of the appearance time alone."""
    sc = _resolved(cfg, base_dir)
    if getattr(sc, "kind", "") != "igd":
        raise NotExact("not an IGD scenario")
    if len(sc.intruders) != 1:
        raise NotExact("more than one intruder")
    spec = sc.intruders[0]
    if spec.policy != "least_risk" or (spec.kind == "hider" and spec.creep):
        raise NotExact(f"intruder policy {spec.policy!r}{' (creeping)' if spec.creep else ''}")
    xs, fails, draws, epochs = robot_path(sc)
    if draws:
        raise NotExact(f"the robots' runs draw from the seed ({', '.join(rng.describe(draws))})")
    lo, hi = appear_window(sc, spec)
    dt = sc.dt
    a_lo = max(0, int(math.ceil((lo - 1e-9) / dt - 1e-12)))
    a_hi = int(math.ceil((hi - 1e-9) / dt))
    p = total = 0.0
    bits = []
    for a in range(a_lo, min(a_hi, len(xs) - 2) + 1):
        w = (min(hi, a * dt + 1e-9) - max(lo, (a - 1) * dt + 1e-9)) / (hi - lo) if hi > lo else float(a == a_lo)
        if w <= 0:
            bits.append("-")
            continue
        hit = _outcome(sc, a, xs, fails)
        bits.append("1" if hit else "0")
        p += w * hit
        total += w
    return {"exact": True, "p_detect": p, "weight": total, "ticks_evaluated": sum(b != "-" for b in bits),
            "window": [lo, hi],
            "a_lo": a_lo, "outcomes": "".join(bits), "dt": dt, "kind": spec.kind, **epochs}


def appear_tick(appear: float, dt: float) -> int:
    """The tick an intruder with appearance time ``appear`` (s) appears at."""
    return int(math.ceil((appear - 1e-9) / dt - 1e-12))
