"""Loading a scenario of any kind: the kind's module (picket/kinds.py) parses, checks and
resolves it; the header every kind shares is checked here (picket/scenarios/common.py)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from picket import kinds
from picket.config import ConfigError, load, read_text, read_toml, to_dict
from picket.scenarios.common import check_common


def parse(data: dict[str, Any], base_dir: Path | None = None) -> Any:
    """Build and check a scenario of any kind from a TOML dict. Raises ConfigError naming the field."""
    if not isinstance(data, dict):
        raise ConfigError("scenario", f"a scenario is a table, not {type(data).__name__}")
    k = kinds.of(data)
    sc = kinds.module(k).parse(data)
    check_common(sc)
    kinds.module(k).check(sc, base_dir)
    return sc


def read(path: str | Path) -> Any:
    p = Path(path)
    if p.suffix == ".json":  # a scenario table as JSON (what `picket sweep` writes)
        try:
            data = json.loads(read_text(p, "scenario"))
        except (ValueError, RecursionError) as e:
            raise ConfigError("scenario", f"JSON syntax error: {e}") from None
        return parse(data, p.parent)
    return parse(read_toml(p, "scenario"), p.parent)


def resolve(sc: Any, seed: int | None = None, base_dir: Path | None = None) -> Any:
    """Concrete numbers only (metres, drawn starts, absolute plug-in paths, the run's seed), by the
    scenario's kind."""
    return kinds.module(kinds.of(sc)).resolve(sc, seed, base_dir)


def dumps(sc: Any) -> str:
    return json.dumps(to_dict(sc), indent=2, sort_keys=True)


def loads(s: str) -> Any:
    d = json.loads(s)
    return load(kinds.scenario_class(kinds.of(d)), d)
