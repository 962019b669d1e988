"""The falsification problem: free parameters mapped to the unit box (a kind maps its own, e.g.
starts on S: launch_scripts/outcomes/<kind>.py), and one evaluation (a run of the in-process
engine). See launch_scripts/falsify/__init__.py."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from launch_scripts.outcomes import of as outcomes
from launch_scripts.outcomes.free import Free, box
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_table
from launch_scripts.sweep.experiment import get_path, scenario_for, set_path
from picket import kinds
from picket.config import ConfigError, to_dict
from picket.scenarios.load import resolve

#: Penalties: a point whose premise fails (plus how far), a point that is not a valid scenario.
PENALTY, INVALID = 1e3, 1e4


# --------------------------------------------------------------------------- free parameters


def _bounds_of(text: str, dim: int, path: str) -> tuple[np.ndarray, np.ndarray]:
    """``LO:HI[,LO:HI...]`` (one pair per coordinate, or one for all)."""
    try:
        pairs = [tuple(float(x) for x in p.split(":")) for p in text.split(",")]
        if any(len(p) != 2 or not p[0] < p[1] for p in pairs):
            raise ValueError
    except ValueError:
        raise ConfigError(f"--bounds {path}",
                          f"wants LO:HI with LO < HI (one pair per coordinate), not {text!r}") from None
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
    resolved = to_dict(sc)
    out = []
    own = outcomes(sc).free
    for path in over:
        f = own(path, sc) if own is not None and path not in bounds else None
        if f is not None:
            out.append(f)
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
        dec, enc = box(lo, hi)
        out.append(Free(path, len(a), dec, enc))
    return out


# --------------------------------------------------------------------------- robustness, premises


# --------------------------------------------------------------------------- one evaluation


def searchable(sc: Any) -> Any:
    """The scenario's kind's outcomes, which give its robustness and premise; ConfigError for a
    kind without them."""
    oc = outcomes(sc)
    if oc.robustness is None or oc.premise is None:
        raise ConfigError("kind", f"picket falsify has no robustness for the {kinds.name_of(sc)!r} kind")
    return oc


def scenario_with(data: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    d = copy.deepcopy(data)
    for path, v in values.items():
        set_path(d, path, v)
    return d


def _load(d: dict[str, Any], base_dir: Path, seed: int) -> Any:
    return resolve(validate_table(scenario_for(d, {}, base_dir)), seed, base_dir)


def evaluate(data: dict[str, Any], base_dir: Path, values: dict[str, Any], seed: int, premise: bool,
             dt_factor: int = 1) -> dict[str, Any]:
    """One point: {robustness, premise, equation, valid, error}. With ``premise`` a point whose
    premise fails at t0 is not run past t0 (its robustness is None)."""
    d = scenario_with(data, values)
    try:
        sc = _load(d, base_dir, seed)
    except ConfigError as e:
        return {"valid": False, "error": str(e), "robustness": None, "premise": None, "equation": ""}
    if dt_factor != 1:
        sc = dataclasses.replace(sc, dt=sc.dt / dt_factor)
    oc = searchable(sc)
    out: dict[str, Any] = {"valid": True, "error": ""}
    if premise and oc.premise_at_t0(sc):  # known at t0: no full run where it fails
        pm, eq = oc.premise(run_inprocess(sc, max_ticks=1), sc)
        out.update(premise=pm, equation=eq)
        if pm < 0:
            return {**out, "robustness": None}
    r = run_inprocess(sc)
    pm, eq = oc.premise(r, sc)
    out.update(premise=pm, equation=eq, robustness=oc.robustness(r, sc), digest=r["digest"])
    return out


def objective(ev: dict[str, Any], premise: bool) -> float:
    """What CMA-ES minimises: the robustness, or a penalty above any robustness."""
    if not ev["valid"]:
        return INVALID
    if premise and ev["premise"] < 0:
        return PENALTY - ev["premise"]
    return float(ev["robustness"])


def _eval_task(args: tuple[Any, ...]) -> dict[str, Any]:
    return evaluate(*args)


