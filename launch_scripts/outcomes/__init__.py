"""What the launch layer shows of each kind's runs: its columns of a sweep's table and their
metrics, its report and figures, the line ``picket run`` ends with, and what ``picket falsify``
searches. One module per kind (intercept.py, igd.py, nav.py), named by its entry in
picket/kinds.py; the sweep, the report, the CLI and falsify ask :func:`of` and name no kind.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from launch_scripts.outcomes.metric import Metric
from picket import kinds

#: (metric, file, y label, title); a second metric after "+" is drawn dashed with open markers
Figure = tuple[str, str, str, str]


@dataclass(frozen=True)
class Outcomes:
    """A kind's outcomes. ``row(summary)``: its columns of results.csv from a run's summary.json;
    ``brief(summary)``: the end of ``picket run``'s last line; ``extra_figures(sd, series, plt,
    tag)``: figures beyond ``figures`` (paths written); ``exact(cfg, cfg_dir)``: the headline's
    exact expectation where the seed drives only ``exact_drive`` ({"exact": bool, "p_detect", ...};
    raises the module's NotExact), described in the report by ``exact_words`` (the variable, how,
    its column). For ``picket falsify``: ``robustness(section, sc)`` (< 0: a counter-example),
    ``premise(section, sc)`` -> (margin >= 0 when the theorem's premise holds, its equation),
    ``premise_at_t0(sc)`` (the premise is known after one tick) and ``free(path, sc)`` (a field
    searched over its own domain, or None: launch_scripts/outcomes/free.py).
    ``section`` is the kind's part of summary.json (:func:`section`), or the world's result.
    ``aliases``: names for ``--record-when`` that are not columns (each row -> value; a row's
    cells are strings as in results.csv)."""

    columns: tuple[str, ...]
    row: Callable[[dict[str, Any]], dict[str, Any]]
    metrics: tuple[Metric, ...]
    shown: tuple[str, ...]
    figures: tuple[Figure, ...]
    brief: Callable[[dict[str, Any]], str]
    extra_figures: Callable[..., list[Path]] | None = None
    exact: Callable[[dict[str, Any], Any], dict[str, Any]] | None = None
    exact_drive: str = ""
    exact_words: tuple[str, str, str] = ("", "", "")  # over what; how it is computed; its column
    robustness: Callable[[dict[str, Any], Any], float] | None = None
    premise: Callable[[dict[str, Any], Any], tuple[float, str]] | None = None
    premise_at_t0: Callable[[Any], bool] = lambda sc: True
    free: Callable[[str, Any], Any] | None = None
    aliases: dict[str, Callable[[dict[str, Any]], Any]] = field(default_factory=dict)


def of(kind: Any) -> Outcomes:
    """The outcomes of a kind: by its name, or of a scenario (or its table)."""
    k = kinds.KINDS.get(kind) if isinstance(kind, str) else kinds.of(kind)
    return kinds.load_obj(k.outcomes)


def section(sc: Any, summary: dict[str, Any]) -> dict[str, Any]:
    """The kind's part of a summary.json (the whole summary for a kind at the top level)."""
    k = kinds.of(sc)
    return summary if k.summary_section is None else (summary.get(k.summary_section) or {})
