"""Experiment files, their grid of points, and each run's identity.

An experiment file::

    name = "dropout_eps"
    scenario = "../scenarios/eps_straight.toml"   # relative to the experiment file
    seeds = 20                                    # seeds first_seed .. first_seed + seeds - 1
    first_seed = 0
    telemetry = false                             # a recording of every run (also: --record)
    engine = "processes"                          # or "inprocess": the same nodes in one process
    timeout = 300.0                               # s, per run
    dt_factors = [5, 25]                          # also run every row at dt/5 and dt/25 ...
    dt_seeds = 30                                 # ... on its first 30 seeds (0: all)
    [base]                                        # overrides applied to every run
    robots = { start = "random" }
    [grid]                                        # every combination is a point
    "faults[0].p" = [0.0, 0.3, 0.6]
    [plot]
    x = "faults[0].p"                             # default: the first grid key
    [[compare]]                                   # arms to compare, seed by seed
    key = "faults[0].p"
    a = 0.6
    b = 0.0
    [robustness]                                  # the headline under perturbations (exact forms)
    "R +10 %" = { "corridor.R" = 1.1 }

A run's **identity** is a hash of everything that decides its outcome: the fully resolved
scenario of its point (``--set`` applied, plug-in files by content), the engine, the seed, the
MAVLink dialect and picket's build (version and a hash of its code). A sweep reuses a finished
run only when its identity matches; the run id names the point by the hash of its scenario, so a
``--set`` gives new runs, never the rows of another configuration.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import json
import re
import subprocess
import sys
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Literal

from launch_scripts.outcomes import of as outcomes
from launch_scripts.run.launcher import validate_table
from picket import kinds
from picket.config import ConfigError, load, read_text, read_toml

#: The code that decides a run's outcome enters the build id: every file of the packages of the
#: nodes (decisions, dynamics, comms), and every project module a run loads (the scenario core and
#: the two engines among them). The sweep, its statistics and report, the CLI and the benchmarks
#: are not loaded by a run: editing them keeps every finished row.
CODE_PACKAGES = ("agents", "world", "comms")
RUN_MODULES = ("launch_scripts.run.engine", "launch_scripts.run.launcher", "launch_scripts.run.zygote")


@dataclass(frozen=True)
class PlotSpec:
    x: str = ""


@dataclass(frozen=True)
class CompareSpec:
    """Two arms of the grid, compared seed by seed at every value of the other grid keys: the
    points where ``key`` is ``a`` against those where it is ``b``."""

    key: str
    a: Any
    b: Any
    label: str = ""


@dataclass(frozen=True)
class Experiment:
    name: str
    scenario: str
    seeds: int = 10
    first_seed: int = 0
    telemetry: bool = True
    timeout: float = 300.0
    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, Any] = field(default_factory=dict)
    plot: PlotSpec = PlotSpec()
    description: str = ""
    engine: Literal["processes", "inprocess"] = "processes"
    compare: tuple[CompareSpec, ...] = ()
    robustness: dict[str, Any] = field(default_factory=dict)
    dt_factors: tuple[int, ...] = ()
    dt_seeds: int = 0

    def __post_init__(self) -> None:
        if not re.match(r"^[A-Za-z0-9_\-]{1,48}$", self.name):
            raise ConfigError("name", "letters, digits, _ and - only (1-48)")
        if self.seeds < 1:
            raise ConfigError("seeds", f"must be >= 1, not {self.seeds}")
        if self.timeout <= 0:
            raise ConfigError("timeout", f"must be > 0, not {self.timeout}")
        for k, v in self.grid.items():
            if not isinstance(v, list) or not v:
                raise ConfigError(f"grid.{k}", "must be a non-empty list of values")
        if self.plot.x and self.plot.x not in self.grid:
            raise ConfigError("plot.x", f"{self.plot.x!r} is not a grid key")
        for i, c in enumerate(self.compare):
            if c.key not in self.grid:
                raise ConfigError(f"compare[{i}].key", f"{c.key!r} is not a grid key")
            for side in ("a", "b"):
                if getattr(c, side) not in self.grid[c.key]:
                    raise ConfigError(f"compare[{i}].{side}", f"{getattr(c, side)!r} is not a value of {c.key}")
        for label, sets in self.robustness.items():
            if not isinstance(sets, dict) or not sets:
                raise ConfigError(f"robustness.{label}", "must be a table of parameter = value")
        if any(f < 2 for f in self.dt_factors):
            raise ConfigError("dt_factors", f"each factor must be an integer >= 2, not {list(self.dt_factors)}")
        if self.dt_seeds < 0:
            raise ConfigError("dt_seeds", f"must be >= 0 (0: every seed), not {self.dt_seeds}")


_PATH_RE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


def set_path(d: dict[str, Any], path: str, value: Any) -> None:
    """Set ``robots.k`` or ``faults[0].p`` in a scenario table (list items are created when the
    index is the next one)."""
    parts = path.split(".")
    cur: Any = d
    for n, part in enumerate(parts):
        m = _PATH_RE.fullmatch(part)
        if m is None:
            raise ConfigError(f"grid.{path}", f"bad parameter path {path!r}")
        key, idx = m.group(1), m.group(2)
        last = n == len(parts) - 1
        if not isinstance(cur, dict):
            raise ConfigError(f"grid.{path}", f"{'.'.join(parts[:n]) or 'the scenario'} is not a table")
        if idx is None:
            if last:
                cur[key] = value
            else:
                cur = cur.setdefault(key, {})
                if not isinstance(cur, dict):
                    raise ConfigError(f"grid.{path}", f"{key} is not a table")
        else:
            lst = cur.setdefault(key, [])
            i = int(idx)
            if not isinstance(lst, list) or i > len(lst):
                raise ConfigError(f"grid.{path}", f"{key}[{i}] does not exist")
            if i == len(lst):
                lst.append({})
            if last:
                lst[i] = value
            else:
                cur = lst[i]


def get_path(d: dict[str, Any], path: str, default: Any = None) -> Any:
    """The value at ``robots.k`` or ``faults[0].p`` in a scenario table, or ``default``."""
    cur: Any = d
    for part in path.split("."):
        m = _PATH_RE.fullmatch(part)
        if m is None or not isinstance(cur, dict) or m.group(1) not in cur:
            return default
        cur = cur[m.group(1)]
        if m.group(2) is not None:
            i = int(m.group(2))
            if not isinstance(cur, list) or i >= len(cur):
                return default
            cur = cur[i]
    return cur


def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def points(ex: Experiment) -> list[dict[str, Any]]:
    keys = list(ex.grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(ex.grid[k] for k in keys))] or [{}]


def scenario_for(base: dict[str, Any], point: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """The scenario table of a grid point: the base with the point's values set, plug-in paths
    made absolute (relative to the scenario's directory)."""
    d = copy.deepcopy(base)
    for k, v in point.items():
        set_path(d, k, v)
    its = d.get("intruders", [])
    for it in its if isinstance(its, list) else []:
        if isinstance(it, dict) and isinstance(it.get("plugin"), str) and it["plugin"] \
                and not Path(it["plugin"]).is_absolute():
            it["plugin"] = str((base_dir / it["plugin"]).resolve())
    return d


def _check_robustness_kind(ex: Any, sc: Any) -> None:
    """``[robustness]`` is computed on exact expectations: an experiment of another kind is refused,
    not silently left without its rows."""
    exact = [k for k in kinds.KINDS.names() if outcomes(k).exact is not None]
    if ex.robustness and kinds.name_of(sc) not in exact:
        raise ConfigError("robustness", f"only for the kinds with an exact expectation ({', '.join(exact)}); "
                                        f"this experiment is of kind {kinds.name_of(sc)!r}")


def with_dt_factor(cfg: dict[str, Any], factor: int) -> dict[str, Any]:
    """The scenario table with dt divided by ``factor`` (the dt-convergence rows)."""
    if factor == 1:
        return cfg
    d = copy.deepcopy(cfg)
    d["dt"] = float(cfg.get("dt", 0.05)) / factor
    return d


# --------------------------------------------------------------------------- identity


_LOADED = """
import importlib, sys
for m in sys.argv[1:]:
    importlib.import_module(m)
from picket import kinds
kinds.preload()
print("\\n".join(sorted({getattr(m, "__file__", None) or "" for m in list(sys.modules.values())})))
"""


def _run_code(root: Path) -> list[Path]:
    """The project files a run can execute (see CODE_PACKAGES), sorted: what a fresh interpreter
    loads to run any kind, and every file of the node packages."""
    out = subprocess.run([sys.executable, "-c", _LOADED, *RUN_MODULES], cwd=root, capture_output=True, text=True,
                         check=True, timeout=120).stdout.split("\n")
    files = {p.resolve() for pkg in CODE_PACKAGES for p in (root / pkg).rglob("*.py")}
    files |= {Path(f).resolve() for f in out if f.endswith(".py") and Path(f).resolve().is_relative_to(root)}
    return sorted(p for p in files if "_generated" not in p.parts
                  and p.relative_to(root).parts[0] in ("picket", "agents", "world", "comms", "launch_scripts"))


@functools.lru_cache(maxsize=1)
def build_id() -> str:
    """picket's version and a hash of the code a run executes (every file :func:`_run_code` lists)."""
    try:
        ver = version("picket")
    except PackageNotFoundError:
        ver = "0+unknown"
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for p in _run_code(root):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return f"{ver}+{h.hexdigest()[:12]}"


@functools.lru_cache(maxsize=1)
def dialect_id() -> str:
    from comms.mavlink import _dialect_hash  # noqa: PLC0415 - pymavlink and the dialect: only for a sweep's identity (--help stays fast)

    return _dialect_hash()


def _outcome_cfg(cfg: dict[str, Any]) -> dict[str, Any]:
    """What of a scenario table decides the outcome: all of it but whether it records (a recording
    does not change a run: same digest on and off), plug-ins by their files' content."""
    d = copy.deepcopy(cfg)
    tel = d.get("telemetry")
    if isinstance(tel, dict):
        tel.pop("enabled", None)
        if not tel:
            del d["telemetry"]
    for it in d.get("intruders", []) if isinstance(d.get("intruders"), list) else []:
        if isinstance(it, dict) and it.get("plugin"):
            try:
                it["plugin_sha256"] = hashlib.sha256(Path(it["plugin"]).read_bytes()).hexdigest()
            except OSError:
                it["plugin_sha256"] = None
    return d


def cfg_key(cfg: dict[str, Any]) -> str:
    """8 hex digits naming a point's resolved scenario (its run ids and cfg file)."""
    return hashlib.sha256(json.dumps(_outcome_cfg(cfg), sort_keys=True).encode()).hexdigest()[:8]


def identity(cfg: dict[str, Any], engine: str, seed: int) -> str:
    """The run's identity: a hash of its resolved scenario, engine, seed, dialect and picket build."""
    doc = {"scenario": _outcome_cfg(cfg), "engine": engine, "seed": int(seed), "dialect": dialect_id(),
           "picket": build_id()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class Loaded:
    """An experiment as it will run: its file, overrides, base scenario and points' scenarios."""

    ex: Experiment
    path: Path
    text: str
    base: dict[str, Any]
    base_dir: Path
    sets: dict[str, Any]
    seeds_override: int | None
    engine_override: str | None
    cfgs: dict[str, dict[str, Any]]  # cfg key -> scenario table
    point_cfg: list[tuple[dict[str, Any], str]]  # (point, cfg key), in grid order

    @property
    def kind(self) -> str:
        return kinds.name_of(self.base)


def read_experiment(path: str | Path, seeds: int | None = None, sets: dict[str, Any] | None = None,
                    engine: str | None = None) -> Loaded:
    """Read and check an experiment and every point's scenario (ConfigError on bad input, before
    anything runs). ``seeds``, ``sets`` (path -> value) and ``engine`` override the file."""
    p = Path(path)
    text = read_text(p, "experiment")
    data = read_toml(p, "experiment")
    if seeds is not None:
        data["seeds"] = seeds
    if engine is not None:
        data["engine"] = engine
    ex = load(Experiment, data)
    try:
        sp = (p.parent / ex.scenario).resolve()
        found = sp.is_file()
    except OSError as e:
        raise ConfigError("scenario", f"bad path {ex.scenario!r}: {e.strerror or e}") from None
    if not found:
        raise ConfigError("scenario", f"file not found: {ex.scenario}")
    base = merge(read_toml(sp, "scenario"), ex.base)
    for k, v in (sets or {}).items():
        set_path(base, k, v)
    cfgs: dict[str, dict[str, Any]] = {}
    point_cfg = []
    variants = [(label, sets_) for label, sets_ in ex.robustness.items()]
    for point in points(ex):
        d = scenario_for(base, point, sp.parent)
        checks = [(f"grid {json.dumps(point)}", d)]
        checks += [(f"robustness.{label}", _with_sets(d, s)) for label, s in variants]
        checks += [(f"dt_factors {f}", with_dt_factor(d, f)) for f in ex.dt_factors]
        for where, dd in checks:  # every run must be of a valid scenario: checked before any runs
            try:
                sc = validate_table(dd)
            except ConfigError as e:
                raise ConfigError(where, str(e)) from None
        _check_robustness_kind(ex, sc)
        key = cfg_key(d)
        cfgs[key] = d
        point_cfg.append((point, key))
    return Loaded(ex, p, text, base, sp.parent, dict(sets or {}), seeds, engine, cfgs, point_cfg)


def _with_sets(cfg: dict[str, Any], sets: dict[str, Any]) -> dict[str, Any]:
    d = copy.deepcopy(cfg)
    for k, v in sets.items():
        set_path(d, k, v)
    return d


# --------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class Task:
    """One run of the sweep: a point at a seed (and a dt factor: 1 for the table's rows)."""

    index: int
    point: dict[str, Any]
    seed: int
    run_id: str
    cfg_key: str  # of its own scenario (dt factor applied)
    identity: str
    dt_factor: int = 1
    point_key: str = ""  # of its point's scenario at the scenario's dt

    def cfg(self, ld: Loaded) -> dict[str, Any]:
        """The scenario table this run runs."""
        return with_dt_factor(ld.cfgs[self.point_key], self.dt_factor)


def tasks_of(ld: Loaded) -> list[Task]:
    """The table's rows (dt factor 1) in grid order, then the dt-convergence rows."""
    ex = ld.ex
    seeds = range(ex.first_seed, ex.first_seed + ex.seeds)
    out: list[Task] = []
    for factor in (1, *ex.dt_factors):
        for point, key in ld.point_cfg:
            cfg = with_dt_factor(ld.cfgs[key], factor)
            k = key if factor == 1 else cfg_key(cfg)
            for s in seeds if factor == 1 or not ex.dt_seeds else seeds[:ex.dt_seeds]:
                out.append(Task(len(out), point, s, f"{ex.name}-{k}-s{s}", k,
                                identity(cfg, ex.engine, s), factor, key))
    return out
