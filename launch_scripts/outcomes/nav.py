"""The navigation kind's outcomes (Ch. 8-11): collisions, the clearance claims of Prop. 8.1 /
9.1 / 10.1, goal reached, the gap condition and Assumption 11.2."""

from __future__ import annotations

import math
from typing import Any

from agents.nav.laws import RULES
from launch_scripts.outcomes import Outcomes
from launch_scripts.outcomes.metric import Metric, flag, num, when
from picket import nodes

COLUMNS = ("collisions", "reached_goal", "min_clearance", "claim_holds", "gap_condition", "switching_steps",
           "baseline_samples", "adjusted_steps", "assumption_11_2", "speed_ratio", "merges", "outside_11_12",
           "pesa_steps_in_band", *(f"{k}_steps" for k in RULES))


def nav_row(nv: dict[str, Any], agents: dict[str, Any]) -> dict[str, Any]:
    """A nav run's row: collisions, goal reached, the minimum clearance over every robot and tick,
    and whether the thesis's claim held — every switching step of every scanning robot kept
    clearance >= ε − μ0 (Prop. 8.1 / 9.1 / 10.1) and no collision."""
    floor = nv["eps"] - nv["mu0"]
    steps = base = band = 0
    holds = nv["collisions"] == 0
    for rb in nv["robots"]:
        if rb["scans"]:
            steps += rb["scans"]
            base += rb["baseline_samples"]
            holds = holds and all(sg["min_clearance"] is None or sg["min_clearance"] >= floor - 1e-9
                                  for sg in rb["segments"])
            band += _in_band(nv, rb, agents.get(nodes.robot(rb["robot"])) or {})
    return {"collisions": nv["collisions"], "reached_goal": nv["reached_goal"],
            "min_clearance": "" if nv["min_clearance"] is None else nv["min_clearance"],
            "claim_holds": holds, "gap_condition": nv["gap_condition"], "switching_steps": steps,
            "baseline_samples": base,
            "adjusted_steps": sum(int((a or {}).get("adjusted_steps") or 0) for a in agents.values()),
            "assumption_11_2": nv.get("assumption_11_2", ""), "speed_ratio": nv.get("obstacle_speed_ratio_max", ""),
            "merges": len(nv.get("merges") or []),
            "outside_11_12": sum(int((a or {}).get("outside_11_12") or 0) for a in agents.values()),
            "pesa_steps_in_band": band,  # (8.6): PESA steps within ε ± μ0, against pesa_steps
            # which rule planned each step, over every planning robot: the thesis's or our goal rule
            **{f"{k}_steps": sum(int(((a or {}).get("rule_counts") or {}).get(k, 0)) for a in agents.values())
               for k in RULES}}


def _in_band(nv: dict[str, Any], rb: dict[str, Any], agent: dict[str, Any]) -> int:
    """The robot's PESA steps whose clearance stayed within ε ± μ0 (8.6)."""
    pesa = {s["step"] for s in agent.get("step_log") or () if s["rule"] == "pesa"}
    return sum(1 for sg in rb["segments"] if sg["step"] in pesa and sg["min_clearance"] is not None
               and abs(sg["min_clearance"] - nv["eps"]) <= nv["mu0"] + 1e-9)


def _moving(r: dict[str, Any]) -> bool:
    """A nav row among moving obstacles (Ch. 11): its largest obstacle speed ratio is above 0."""
    return (num(r.get("speed_ratio")) or 0.0) > 0.0


def row(s: dict[str, Any]) -> dict[str, Any]:
    return nav_row(s["nav"], s.get("agents") or {})


def _collided(r: dict[str, Any]) -> bool:
    return (num(r["collisions"]) or 0) > 0


METRICS = (
    Metric("collision_rate", "runs with a collision", "rate", _collided, -1, verdict=True),
    Metric("claim_rate", "claim holds", "rate", lambda r: flag(r["claim_holds"]), +1, headline=True, verdict=True),
    Metric("reach_rate", "reached goal", "rate", lambda r: flag(r["reached_goal"]), +1),
    Metric("min_clearance", "mean minimum clearance", "mean", lambda r: num(r["min_clearance"]), +1, unit="m"),
    Metric("switching_steps", "switching steps", "mean", lambda r: num(r["switching_steps"])),
    Metric("baseline_samples", "100-ms samples", "mean", lambda r: num(r["baseline_samples"])),
    Metric("gap_share", "gap condition holds", "rate", lambda r: flag(r["gap_condition"])),
    Metric("collision_rate_when_gap", "runs with a collision where the gap condition holds", "rate",
           when(lambda r: flag(r["gap_condition"]) is True, _collided), -1),
    # Ch. 11's metrics are defined only among moving obstacles (a static field meets (11.2) vacuously)
    Metric("assumption_11_2_share", "(11.2) held", "rate", when(_moving, lambda r: flag(r["assumption_11_2"]))),
    Metric("collision_rate_when_11_2", "runs with a collision where (11.2) held", "rate",
           when(lambda r: _moving(r) and flag(r["assumption_11_2"]) is True, _collided), -1, verdict=True),
    Metric("merges", "merges", "mean", when(_moving, lambda r: num(r["merges"]))),
)


def brief(s: dict[str, Any]) -> str:
    nv = s.get("nav") or {}
    return (f"{nv.get('collisions')} collisions, goal {'reached' if nv.get('reached_goal') else 'not reached'}, "
            f"minimum clearance {nv.get('min_clearance')} m (ε = {nv.get('eps')} m)")


def robustness(r: dict[str, Any], sc: Any) -> float:
    """The smallest clearance of a switching step less ε − μ0, and the run's minimum clearance (m)."""
    floor = r["eps"] - r["mu0"]
    steps = [sg["min_clearance"] for rb in r["robots"] if rb["scans"] for sg in rb["segments"]
             if sg["min_clearance"] is not None]
    rob = (min(steps) - floor) if steps else math.inf
    if r.get("min_clearance") is not None:
        rob = min(rob, float(r["min_clearance"]))
    return rob if math.isfinite(rob) else float(r["eps"])


def premise(r: dict[str, Any], sc: Any) -> tuple[float, str]:
    """Every claim of Ch. 8–11 presupposes a start at least ε from every obstacle (margin: the
    smallest clearance at t0 less ε, m); Ch. 9–10 also the gap condition (±1), Ch. 11 (11.2)."""
    c0 = r.get("clearance_t0")
    start = math.inf if c0 is None else float(c0) - float(r["eps"])
    if sc.robots.law == "vff":
        return min(start, 1.0 - float(r["obstacle_speed_ratio_max"])), "Assumption 11.2, start ≥ ε"
    if sc.robots.law == "pesa":
        return min(start, 1.0), "Prop. 8.1: start ≥ ε"
    return min(start, 1.0 if r["gap_condition"] else -1.0), "(9.10)/(10.20), start ≥ ε"


OUTCOMES = Outcomes(
    COLUMNS, row, METRICS,
    shown=("collision_rate", "claim_rate", "reach_rate", "min_clearance", "switching_steps", "baseline_samples",
           "collision_rate_when_gap", "assumption_11_2_share", "collision_rate_when_11_2", "merges"),
    figures=(("collision_rate+reach_rate", "collisions.png", "fraction of runs", "collisions and goal reached"),),
    brief=brief, robustness=robustness, premise=premise,
    # Ch. 11's premise (11.2) is a property of the whole run: the field is only known by running it
    premise_at_t0=lambda sc: sc.robots.law != "vff", aliases={"collided": _collided})
