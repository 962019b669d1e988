"""The thesis's tables of Ch. 8–10, measured: ``picket nav-tables [--out DIR] [--dt-factors 5,25]``.

Runs scenarios/pesa_one.toml (Table 8.1), mpesa_three.toml (Table 9.1) and trap_table101.toml
(Table 10.1), each as the thesis has it (``safety = "off"``) with the in-process engine (the same
nodes and frames as ``picket run``, the same trajectory digest — tests/kinds/nav/test_nav.py), and writes
markdown: per switching step the world's minimum distance of the planning robot to each obstacle
(on the fine step, over the segment that step planned), its rule, the claim ε − μ0, and the
sensor samples against sampling every 100 ms (10.21); then each claim at dt/5 and dt/25. The
markdown goes to stdout, or with ``--out DIR`` to ``DIR/obstacles_tables.md`` (``DIR`` created if
missing; ``--out docs/results`` regenerates docs/results/obstacles_tables.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_file
from launch_scripts.run.outdir import help_text, out_file
from picket.runinfo import write_text_atomic
from picket.scenarios.load import resolve

ROOT = Path(__file__).resolve().parents[2]
#: the file ``--out DIR`` writes: DIR/obstacles_tables.md (the name docs/results/obstacles.md links)
OUT_NAME = "obstacles_tables.md"


#: (label, scenario file, the readings changed from the file's defaults); each table is made under the
#: default reading and under the earlier one it replaced (docs/nav.md)
SETUPS: tuple[tuple[str, str, dict[str, str]], ...] = (("Table 8.1, PESA", "pesa_one.toml", {}),
          ("Table 8.1, PESA, p1 the nearest point", "pesa_one.toml", {"pesa_points": "nearest"}),
          ("Table 9.1, modified PESA", "mpesa_three.toml", {}),
          ("Table 10.1, trapping", "trap_table101.toml", {}),
          ("Table 10.1, trapping, I = L1j''/4", "trap_table101.toml", {"trap_I": "quarter"}))


def _run(name: str, safety: str = "off", dt_factor: int = 1, **readings: str) -> tuple[Any, dict[str, Any]]:
    """One set-up as the thesis has it (or with ``safety``), at dt / ``dt_factor``, with ``readings``
    (robots fields) changed."""
    path = ROOT / "scenarios" / name
    sc = resolve(validate_file(path), None, path.parent)
    sc = dataclasses.replace(sc, dt=sc.dt / dt_factor, robots=dataclasses.replace(sc.robots, safety=safety, **readings))
    return sc, run_inprocess(sc)


def claim_row(sc: Any, r: dict[str, Any]) -> dict[str, Any]:
    """The clearance claim of (8.6)/(9.14)/(10.14) on one run: the smallest per-step clearance of
    every planning robot (m), the bound ε − μ0 (m), the collisions and whether the claim holds
    (smallest ≥ ε − μ0 and no collision)."""
    low = min(s["min_clearance"] for rb in r["robots"] for s in rb["segments"])
    bound = sc.robots.eps - sc.mu0
    return {"dt": sc.dt, "steps": max(len(rb["segments"]) for rb in r["robots"]), "low": low, "bound": bound,
            "collisions": r["collisions"], "holds": low >= bound - 1e-9 and r["collisions"] == 0}


def dt_table(factors: tuple[int, ...], at_dt: dict[str, tuple[Any, dict[str, Any]]] | None = None) -> list[str]:
    """Each set-up's verdict at dt and at dt / f for every f in ``factors``; ``at_dt``: the runs at
    dt already made (set-up label -> (scenario, result)), not made again."""
    at_dt = at_dt or {}
    lines = ["### The claims against dt", "",
             "Each set-up re-run with dt divided by 1, " + ", ".join(str(f) for f in factors) +
             " (the same obstacles, starts and sojourn time; the planning is event-driven, so only the "
             "integration and the contact checks get finer).", "",
             "| set-up | dt (s) | switching steps (most of any robot) | smallest clearance (m) | ε − μ0 (m) | "
             "collisions | claim holds |", "|---|---|---|---|---|---|---|"]
    for label, name, readings in SETUPS:
        for f in (1, *factors):
            c = claim_row(*(at_dt[label] if f == 1 and label in at_dt else _run(name, dt_factor=f, **readings)))
            lines.append(f"| {label} | {c['dt']:g} | {c['steps']} | {c['low']:.4f} | {c['bound']:.3f} | "
                         f"{c['collisions']} | {'yes' if c['holds'] else 'NO'} |")
    return lines + [""]


def _f(x: float | None, nd: int = 3) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def _reading(sc: Any) -> str:
    r = sc.robots
    if r.law == "pesa":
        return f"pesa_points = \"{r.pesa_points}\""
    return f"trap_I = \"{r.trap_I}\"" if r.law == "trap" else ""


def table_81(sc: Any, r: dict[str, Any]) -> list[str]:
    eps, mu0 = sc.robots.eps, sc.mu0
    segs = r["robots"][0]["segments"]
    rules = {s["step"]: s["rule"] for s in r["agents"]["r1"]["step_log"]}
    d = [s["min_clearance"] for s in segs]
    lines = [f"### Table 8.1 — PESA, the leader's clearance per switching step ({_reading(sc)})", "",
             f"`scenarios/pesa_one.toml`: ε = {eps} m, μ0 = {sc.robots.mu0:.0%} of ε = {mu0:.3f} m, "
             f"R = {sc.sensor.R} m, {sc.sensor.n_rays} rays, 1 leader + {sc.n_robots - 1} followers.", "",
             "| step | rule | min distance to the obstacle (m) | error (d − ε)/ε | within ε ± μ0 |",
             "|---|---|---|---|---|"]
    for s in segs:
        e = (s["min_clearance"] - eps) / eps
        lines.append(f"| {s['step']} | {rules.get(s['step'], '?')} | {_f(s['min_clearance'])} | {e:+.1%} | "
                     f"{'yes' if abs(s['min_clearance'] - eps) <= mu0 + 1e-9 else 'no'} |")
    pesa = [s["min_clearance"] for s in segs if rules.get(s["step"]) == "pesa"]
    lines += ["", f"All {len(d)} steps: mean {statistics.mean(d):.3f} m, sd {statistics.pstdev(d):.3f} m, "
                  f"min {min(d):.3f} m, mean error {(statistics.mean(d) - eps) / eps:+.2%}. "
                  f"PESA steps only ({len(pesa)}): mean {statistics.mean(pesa):.3f} m, "
                  f"min {min(pesa):.3f} m, max {max(pesa):.3f} m, mean error "
                  f"{(statistics.mean(pesa) - eps) / eps:+.2%} (thesis: 7 steps, mean 1.044 m, error 4.21 %). "
                  f"Lower bound ε − μ0 = {eps - mu0:.3f} m kept at every step: "
                  f"{'yes' if min(d) >= eps - mu0 - 1e-9 else 'NO'}; collisions: {r['collisions']}.", ""]
    return lines


def table_91(sc: Any, r: dict[str, Any]) -> list[str]:
    eps, mu0 = sc.robots.eps, sc.mu0
    segs = r["robots"][0]["segments"]
    rules = {s["step"]: s["rule"] for s in r["agents"]["r1"]["step_log"]}
    dm = 10.0  # the thesis's table is in decimetres
    lines = ["### Table 9.1 — modified PESA, the leader's distance to each obstacle per switching step (dm)", "",
             f"`scenarios/mpesa_three.toml`: ε = {eps * dm:.1f} dm, μ0 = {sc.robots.mu0:.1f} ε, "
             f"{r['n_obstacles']} obstacles, 1 leader + {sc.n_robots - 1} followers.", "",
             "| step | rule | " + " | ".join(f"obstacle {j + 1}" for j in range(r["n_obstacles"])) + " | >= ε − μ0 |",
             "|---|---|" + "---|" * (r["n_obstacles"] + 1)]
    for s in segs:
        lines.append(f"| {s['step']} | {rules.get(s['step'], '?')} | " +
                     " | ".join(_f(c * dm, 2) for c in s["per_obstacle"]) +
                     f" | {'yes' if s['min_clearance'] >= eps - mu0 - 1e-9 else 'no'} |")
    low = min(s["min_clearance"] for s in segs)
    rc = r["agents"]["r1"]["rule_counts"]
    lines += ["", "The leader's rules: " + ", ".join(f"{k} {v}" for k, v in rc.items() if v) +
              f" — {rc['mpesa']} of {sum(rc.values())} steps are modified PESA (9.13)–(9.15); goal/free are "
              "our rule (straight at the goal when that clears every visible obstacle by ε).", "",
              f"{len(segs)} switching steps (thesis: 11); smallest distance {low * dm:.2f} dm against "
                  f"ε − μ0 = {(eps - mu0) * dm:.2f} dm (thesis: 0.82 dm at step 11); collisions: {r['collisions']}; "
                  f"followers' smallest distance {min(rb['min_clearance'] for rb in r['robots'][1:]) * dm:.2f} dm.", ""]
    return lines


def table_101(sc: Any, r: dict[str, Any]) -> list[str]:
    eps, mu0 = sc.robots.eps, sc.mu0
    dm = 10.0
    n_sw = max(len(rb["segments"]) for rb in r["robots"])
    lines = [f"### Table 10.1 — decentralised trapping, each robot's distance to its nearest obstacle per switching "
             f"step (dm; {_reading(sc)})", "",
             f"`scenarios/trap_table101.toml`: ε = {eps * dm:.1f} dm, μ0 = {sc.robots.mu0:.1f} ε, "
             f"{r['n_obstacles']} obstacles, {sc.n_robots} robots planning alone, "
             f"v = {sc.robots.v * 1000:.0f} mm/s.", "",
             "| robot (nearest obstacle) | " + " | ".join(f"SW{k + 1}" for k in range(n_sw)) + " |",
             "|---|" + "---|" * n_sw]
    for rb in r["robots"]:
        cells = [f"{s['min_clearance'] * dm:.2f} (o{s['obstacle'] + 1})" for s in rb["segments"]]
        lines.append(f"| robot {rb['robot']} | " + " | ".join(cells + [""] * (n_sw - len(cells))) + " |")
    low = min(s["min_clearance"] for rb in r["robots"] for s in rb["segments"])
    lines += ["", f"Smallest distance {low * dm:.2f} dm against ε − μ0 = {(eps - mu0) * dm:.2f} dm "
                  f"(thesis: 1.52 dm, robot 3, obstacle 4); collisions: {r['collisions']}; every robot at its "
                  f"goal: {'yes' if r['reached_goal'] else 'no'}.", ""]
    return lines


def energy_table(sc: Any, r: dict[str, Any]) -> list[str]:
    e = sc.energy
    lines = ["### Sensor samples and energy, switching sensing against sampling every 100 ms (10.21)", "",
             f"`scenarios/trap_table101.toml`; p_s = c_s0 + c_s1·f_s with c_s0 = {e.c_s0} W (sensor on), "
             f"c_s1 = {e.c_s1} J per sample (illustrative coefficients: the thesis gives none); the sensor is "
             f"on for the sojourn ({sc.robots.sojourn} s) at each switching point. Motion (not in the thesis): "
             f"p_m = c_m0 + c_m1·|v| with c_m0 = {e.c_m0} W, c_m1 = {e.c_m1} W·s/m while moving (the linear "
             "model of Mei et al., ICAR 2005, Pioneer 3-DX; illustrative: the figures are not checked against the "
             "paper here). Total = switching sensing + motion.", "",
             "| robot | mission (s) | path (m) | switching samples | 100-ms samples | ratio | sensing (J) "
             "| 100-ms sensing (J) | motion (J) | total (J) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for rb in r["robots"]:
        lines.append(f"| {rb['robot']} | {rb['mission_s']:.2f} | {rb['path_length']:.2f} | {rb['scans']} | "
                     f"{rb['baseline_samples']} | {rb['baseline_samples'] / max(1, rb['scans']):.1f}× | "
                     f"{rb['sensing_energy_J']:.3f} | {rb['baseline_sensing_energy_J']:.3f} | "
                     f"{rb['motion_energy_J']:.3f} | {rb['total_energy_J']:.3f} |")
    lines += ["", "Thesis: 256 → 8 for robot 1 (28 dm at 500 mm/s; but 2.8 m at 0.5 m/s is 5.6 s, 56 samples at "
                  "100 ms: the thesis's 256 does not follow from its own path and speed).", ""]
    return lines


def render(factors: tuple[int, ...] = (5, 25)) -> tuple[str, float]:
    t0 = time.monotonic()
    runs = {label: _run(name, dt_factor=1, **readings) for label, name, readings in SETUPS}
    tables = {"pesa_one.toml": table_81, "mpesa_three.toml": table_91, "trap_table101.toml": table_101}
    out: list[str] = []
    for label, name, _ in SETUPS:
        out += tables[name](*runs[label])
    out += energy_table(*runs[SETUPS[3][0]])
    if factors:
        out += dt_table(factors, runs)
    return "\n".join(out), time.monotonic() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="picket nav-tables")
    ap.add_argument("--out", metavar="DIR", default=None, help=help_text(OUT_NAME, "stdout"))
    ap.add_argument("--dt-factors", default="5,25",
                    help="also run every set-up at dt/F for each F (comma-separated; '' for none)")
    a = ap.parse_args(argv)
    out = out_file(a.out, OUT_NAME)
    md, wall = render(tuple(int(f) for f in a.dt_factors.split(",") if f.strip()))
    md += f"\n_Generated by `picket nav-tables` in {wall:.1f} s._\n"
    if out is not None:
        write_text_atomic(out, md)
    else:
        sys.stdout.write(md)
    return exits.OK


if __name__ == "__main__":
    raise SystemExit(main())
