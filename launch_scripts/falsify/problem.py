"""The falsification problem: free parameters mapped to the unit box, each kind's robustness and
premise, and one evaluation (a run of the in-process engine). See launch_scripts/falsify/__init__.py."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from launch_scripts.sweep.experiment import get_path, set_path
from picket import kinds
from picket.config import ConfigError

#: Penalties: a point whose premise fails (plus how far), a point that is not a valid scenario.
PENALTY, INVALID = 1e3, 1e4


# --------------------------------------------------------------------------- free parameters


@dataclass(frozen=True)
class Free:
    """One field searched over: ``dim`` unit-box coordinates decoded into its value."""

    path: str
    dim: int
    decode: Callable[[np.ndarray], Any]
    encode: Callable[[Any], np.ndarray]


def _box(lo: np.ndarray, hi: np.ndarray) -> tuple[Callable, Callable]:
    def dec(u: np.ndarray) -> Any:
        v = lo + np.clip(u, 0, 1) * (hi - lo)
        return float(v[0]) if len(v) == 1 else [float(x) for x in v]

    def enc(v: Any) -> np.ndarray:
        a = np.atleast_1d(np.asarray(v, float))
        return np.clip((a - lo) / np.where(hi > lo, hi - lo, 1.0), 0, 1)

    return dec, enc


def _robot_starts(sc: Any) -> Free:
    """robots.start on S (Ch. 3–6): n arc lengths, sorted; on the siege ring each group on its half."""
    L = sc.build_curve().length
    n = sc.robots.n
    halves = [(0.0, L / 2, sc.m1), (L / 2, L, n - sc.m1)] if sc.siege else [(0.0, L, n)]

    def dec(u: np.ndarray) -> Any:
        out, i = [], 0
        for a, b, k in halves:
            out += sorted(float(a + x * (b - a)) for x in np.clip(u[i:i + k], 0, 1))
            i += k
        return out

    def enc(v: Any) -> np.ndarray:
        out, i = [], 0
        for a, b, k in halves:
            out += [(x - a) / (b - a) for x in v[i:i + k]]
            i += k
        return np.clip(np.asarray(out), 0, 1)

    return Free("robots.start", n, dec, enc)


def _intruder_start(path: str, sc: Any) -> Free:
    """intruders[j].start in R (Ch. 3–6): the disk by polar coordinates, a polygon by its bounding
    box (points outside R are not valid scenarios: penalised)."""
    rg = sc.region
    if rg.kind == "disk":
        c, r = np.asarray(rg.center, float), rg.radius * (1 - 1e-9)

        def dec(u: np.ndarray) -> Any:
            u = np.clip(u, 0, 1)
            p = c + r * math.sqrt(u[0]) * np.array([math.cos(2 * math.pi * u[1]), math.sin(2 * math.pi * u[1])])
            return [float(p[0]), float(p[1])]

        def enc(v: Any) -> np.ndarray:
            d = np.asarray(v, float) - c
            return np.asarray([min(1.0, float(d @ d) / r ** 2), (math.atan2(d[1], d[0]) / (2 * math.pi)) % 1.0])

        return Free(path, 2, dec, enc)
    vs = np.asarray(rg.vertices, float)
    dec, enc = _box(vs.min(axis=0), vs.max(axis=0))
    return Free(path, 2, dec, enc)


def _bounds_of(text: str, dim: int, path: str) -> tuple[np.ndarray, np.ndarray]:
    """``LO:HI[,LO:HI...]`` (one pair per coordinate, or one for all)."""
    try:
        pairs = [tuple(float(x) for x in p.split(":")) for p in text.split(",")]
        if any(len(p) != 2 or not p[0] < p[1] for p in pairs):
            raise ValueError
    except ValueError:
        raise ConfigError(f"--bounds {path}", f"wants LO:HI with LO < HI (one pair per coordinate), not {text!r}") from None
    if len(pairs) == 1:
        pairs *= dim
    if len(pairs) != dim:
        raise ConfigError(f"--bounds {path}", f"{path} has {dim} coordinates, {len(pairs)} pairs given")
    return np.asarray([p[0] for p in pairs]), np.asarray([p[1] for p in pairs])


def free_params(data: dict[str, Any], sc: Any, over: list[str], bounds: dict[str, str]) -> list[Free]:
    """The searched fields: ``robots.start`` and ``intruders[j].start`` of Ch. 3–6 are mapped
    onto S and R; any other numeric field (a number or a list of numbers, e.g. ``robots.v_max``,
    ``faults[0].start``, ``obstacles[0].centre``) within ``--bounds``, by default ±50 % of its
    value in the resolved scenario (a fault time: [0, duration])."""
    from picket.config import to_dict

    resolved = to_dict(sc)
    out = []
    for path in over:
        if path == "robots.start" and kinds.name_of(sc) == "intercept" and path not in bounds:
            out.append(_robot_starts(sc))
            continue
        if path.startswith("intruders[") and path.endswith("].start") and kinds.name_of(sc) == "intercept" \
                and path not in bounds:
            out.append(_intruder_start(path, sc))
            continue
        v = get_path(resolved, path)
        if v is None:
            v = get_path(data, path)
        if not isinstance(v, (int, float, list, tuple)) or isinstance(v, bool) or \
                (isinstance(v, (list, tuple)) and not all(isinstance(x, (int, float)) for x in v)):
            raise ConfigError(f"--over {path}", f"not a numeric field of this scenario ({v!r})")
        a = np.atleast_1d(np.asarray(v, float))
        if path in bounds:
            lo, hi = _bounds_of(bounds[path], len(a), path)
        elif path.startswith("faults[") and path.endswith(".start"):
            lo, hi = np.zeros(1), np.full(1, float(sc.duration))
        else:
            span = np.where(a != 0, 0.5 * np.abs(a), 1.0)
            lo, hi = a - span, a + span
        dec, enc = _box(lo, hi)
        out.append(Free(path, len(a), dec, enc))
    return out


# --------------------------------------------------------------------------- robustness, premises


def _intercept_robustness(r: dict[str, Any], sc: Any) -> float:
    cr = r.get("crossings") or []
    return min(c["margin"] for c in cr) if cr else float(sc.robots.eps)


def _nav_robustness(r: dict[str, Any], sc: Any) -> float:
    floor = r["eps"] - r["mu0"]
    steps = [sg["min_clearance"] for rb in r["robots"] if rb["scans"] for sg in rb["segments"]
             if sg["min_clearance"] is not None]
    rob = (min(steps) - floor) if steps else math.inf
    if r.get("min_clearance") is not None:
        rob = min(rob, float(r["min_clearance"]))
    return rob if math.isfinite(rob) else float(r["eps"])


ROBUSTNESS: dict[str, Callable[[dict[str, Any], Any], float]] = {
    "intercept": _intercept_robustness,
    "nav": _nav_robustness,
}


def _intercept_premise(r: dict[str, Any], sc: Any) -> tuple[float, str]:
    """(margin, equation): >= 0 when the premise holds at t0."""
    conds = r.get("condition_t0") or []
    eps = float(sc.robots.eps)
    if sc.siege:
        return eps - max(c["max_H"] for c in conds), "(5.22)"
    if sc.robots.law == "cell_guard":
        return eps - max(c["C_worst"] for c in conds), "(C)"
    return min(eps - c["W_t0"] for c in conds), "(3.7)" if sc.robots.k == 1 else "(4.9)"


def _nav_premise(r: dict[str, Any], sc: Any) -> tuple[float, str]:
    """Every claim of Ch. 8–11 presupposes a start at least ε from every obstacle (margin: the
    smallest clearance at t0 less ε, m); Ch. 9–10 also the gap condition (±1), Ch. 11 (11.2)."""
    c0 = r.get("clearance_t0")
    start = math.inf if c0 is None else float(c0) - float(r["eps"])
    if sc.robots.law == "vff":
        return min(start, 1.0 - float(r["obstacle_speed_ratio_max"])), "Assumption 11.2, start ≥ ε"
    if sc.robots.law == "pesa":
        return min(start, 1.0), "Prop. 8.1: start ≥ ε"
    return min(start, 1.0 if r["gap_condition"] else -1.0), "(9.10)/(10.20), start ≥ ε"


PREMISES: dict[str, Callable[[dict[str, Any], Any], tuple[float, str]]] = {
    "intercept": _intercept_premise,
    "nav": _nav_premise,
}


# --------------------------------------------------------------------------- one evaluation


def scenario_with(data: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    d = copy.deepcopy(data)
    for path, v in values.items():
        set_path(d, path, v)
    return d


def _load(d: dict[str, Any], base_dir: Path, seed: int) -> Any:
    from launch_scripts.launcher import validate_table
    from launch_scripts.sweep.experiment import scenario_for
    from picket.scenarios.load import resolve

    return resolve(validate_table(scenario_for(d, {}, base_dir)), seed, base_dir)


def evaluate(data: dict[str, Any], base_dir: Path, values: dict[str, Any], seed: int, premise: bool,
             dt_factor: int = 1) -> dict[str, Any]:
    """One point: {robustness, premise, equation, valid, error}. With ``premise`` a point whose
    premise fails at t0 is not run past t0 (its robustness is None)."""
    import dataclasses

    from launch_scripts.engine import run_inprocess

    d = scenario_with(data, values)
    try:
        sc = _load(d, base_dir, seed)
    except ConfigError as e:
        return {"valid": False, "error": str(e), "robustness": None, "premise": None, "equation": ""}
    if dt_factor != 1:
        sc = dataclasses.replace(sc, dt=sc.dt / dt_factor)
    kind = kinds.name_of(sc)
    if kind not in ROBUSTNESS:
        raise ConfigError("kind", f"picket falsify has no robustness for the {kind!r} kind")
    out: dict[str, Any] = {"valid": True, "error": ""}
    if premise and (kind == "intercept" or sc.robots.law != "vff"):  # known at t0: no full run where it fails
        pm, eq = PREMISES[kind](run_inprocess(sc, max_ticks=1), sc)
        out.update(premise=pm, equation=eq)
        if pm < 0:
            return {**out, "robustness": None}
    r = run_inprocess(sc)
    pm, eq = PREMISES[kind](r, sc)
    out.update(premise=pm, equation=eq, robustness=ROBUSTNESS[kind](r, sc), digest=r["digest"])
    return out


def objective(ev: dict[str, Any], premise: bool) -> float:
    """What CMA-ES minimises: the robustness, or a penalty above any robustness."""
    if not ev["valid"]:
        return INVALID
    if premise and ev["premise"] < 0:
        return PENALTY - ev["premise"]
    return float(ev["robustness"])


def _eval_task(args: tuple) -> dict[str, Any]:
    return evaluate(*args)


