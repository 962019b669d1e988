"""Blueprints as data: each kind describes its layout as a :class:`Layout` of :class:`View` s,
:func:`build` turns it into a rerun blueprint, and :func:`read_views` reads the blueprint back out
of a recording file, so a test can check every view against the entities the run logged.

Entity filters follow Rerun's documented rules (rerun.io/docs, "entity path filter syntax"):
one rule per line, ``+`` (the default) includes and ``-`` excludes, a ``/**`` suffix matches a path
and every descendant, a path without it matches that entity alone, ``$origin`` is the view's
origin, the most specific matching rule wins (the last of equally specific ones), and a path no
rule matches is left out. There is no other wildcard: ``/agents/*/law`` matches nothing."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import rerun.blueprint

#: what each view class draws (archetype names as the .rrd columns spell them)
DRAWS = {"map": ("Points2D", "LineStrips2D", "Boxes2D", "Ellipses2D", "Arrows2D"),
         "series": ("Scalars",), "text": ("TextLog",)}
#: rerun's class identifier of each view class, as the blueprint store holds it
CLASS_ID = {"map": "2D", "series": "TimeSeries", "text": "TextLog"}


@dataclass(frozen=True)
class View:
    """One view: ``cls`` a key of DRAWS, ``origin`` an entity path, ``contents`` filter rules."""

    cls: str
    name: str
    origin: str = "/"
    contents: tuple[str, ...] = ("+ $origin/**",)
    #: maps: (entity, archetype) whose labels this view hides (they would cover each other)
    hide_labels: tuple[tuple[str, str], ...] = ()
    #: maps: the world rectangle shown at first, (x_min, x_max, y_min, y_max) in m; None: fit
    bounds: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class Layout:
    """Tabs of maps on the left (the first is the whole swarm), a column of views on the right."""

    maps: tuple[View, ...]
    side: tuple[View, ...]
    shares: tuple[int, int] = (3, 2)

    def views(self) -> tuple[View, ...]:
        return self.maps + self.side


def framed(maps: tuple[View, ...], pts: np.ndarray, margin: float = 0.1) -> tuple[View, ...]:
    """The maps with their first frame set to the bounding box of ``pts`` ((k, 2) m), widened by
    ``margin`` of its size on every side."""
    p = np.asarray(pts, float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if not len(p):
        return maps
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = margin * max(float((hi - lo).max()), 1.0)
    b = (float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + pad))
    return tuple(replace(v, bounds=b) for v in maps)


def build(layout: Layout) -> rerun.blueprint.Blueprint:
    """The rerun blueprint of a layout."""
    import rerun as rr  # noqa: PLC0415 - rerun takes ~0.5 s to import; not every process records
    import rerun.blueprint as rrb  # noqa: PLC0415 - rerun takes ~0.5 s to import; not every process records

    make = {"map": rrb.Spatial2DView, "series": rrb.TimeSeriesView, "text": rrb.TextLogView}

    def one(v: View) -> rrb.View:
        kw: dict[str, Any] = {}
        if v.hide_labels:
            kw["overrides"] = {e: getattr(rr, arch).from_fields(show_labels=False) for e, arch in v.hide_labels}
        if v.bounds is not None:  # the maps are drawn with y flipped (y up): flip the range too
            x0, x1, y0, y1 = v.bounds
            kw["visual_bounds"] = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[-y1, -y0])
        return make[v.cls](origin=v.origin, contents=list(v.contents), name=v.name, **kw)

    left = one(layout.maps[0]) if len(layout.maps) == 1 else rrb.Tabs(*[one(v) for v in layout.maps])
    right = rrb.Vertical(*[one(v) for v in layout.side])
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=list(layout.shares)),
                         collapse_panels=True)


def _rule(line: str, origin: str) -> tuple[bool, str, bool]:
    """(include, path, subtree) of one filter rule."""
    s = line.strip()
    inc = not s.startswith("-")
    s = s[1:].strip() if s[:1] in "+-" else s
    s = s.replace("$origin", origin.rstrip("/") or "")
    sub = s.endswith("/**")
    p = s[:-3] if sub else s
    p = "/" + p.strip("/") if p.strip("/") else "/"
    return inc, p, sub


def matches(contents: tuple[str, ...] | list[str], origin: str, path: str) -> bool:
    """Whether an entity ``path`` is in a view with these filter rules and origin (module doc)."""
    path = "/" + path.strip("/")
    best: tuple[int, bool] | None = None
    for line in contents:
        if not line.strip():
            continue
        inc, p, sub = _rule(line, origin)
        if sub:
            hit = p == "/" or path == p or path.startswith(p + "/")
        else:
            hit = path == p
        if not hit:
            continue
        spec = 2 * (0 if p == "/" else p.count("/")) + (0 if sub else 1)
        if best is None or spec >= best[0]:
            best = (spec, inc)
    return bool(best and best[1])


def read_views(path: Path) -> list[View]:
    """The views of the blueprint stored in a recording file (RrdReader: class, name, origin and
    the filter rules), in no particular order."""
    from rerun.chunk import RrdReader  # noqa: PLC0415 - rerun takes ~0.5 s to import; only a reader needs it

    r = RrdReader(str(path))
    stores = r.blueprints()
    if not stores:
        return []
    inv = {v: k for k, v in CLASS_ID.items()}
    heads: dict[str, dict[str, list[str]]] = {}  # view -> column -> its last cell (cells are lists)
    for c in r.stream(store=stores[-1]):
        e = c.entity_path
        if not e.startswith("/view/"):
            continue
        rb = c.to_record_batch()
        cols = {f.name for f in rb.schema}
        key = e.split("/")[2]
        d = heads.setdefault(key, {})
        for col, name in (("ViewBlueprint:class_identifier", "cls"), ("ViewBlueprint:display_name", "name"),
                          ("ViewBlueprint:space_origin", "origin"), ("ViewContents:query", "contents")):
            if col in cols:
                vals = [v for v in rb.column(col).to_pylist() if v]
                if vals:
                    d[name] = vals[-1]
    out = []
    for d in heads.values():
        cls = _first(d, "cls")
        out.append(View(inv.get(cls, cls), _first(d, "name"), _first(d, "origin") or "/",
                        tuple(d.get("contents") or ())))
    return out


def _first(cells: dict[str, list[str]], column: str) -> str:
    """The first value of a view's cell of ``column`` ("" when it has none)."""
    return (cells.get(column) or [""])[0]


def archetypes(path: Path) -> dict[str, set[str]]:
    """Entity path -> the archetypes it has data of (non-empty, non-static rows or static rows of
    a drawable), read with RrdReader from the recording (not the blueprint) store."""
    from rerun.chunk import RrdReader  # noqa: PLC0415 - rerun takes ~0.5 s to import; only a reader needs it

    r = RrdReader(str(path))
    rec = [s for s in r.recordings() if s.kind == "recording"]
    out: dict[str, set[str]] = {}
    for c in r.stream(**({"store": rec[0]} if rec else {})):
        if not c.num_rows:
            continue
        rb = c.to_record_batch()
        data = {f.name.split(":")[0] for f in rb.schema if ":" in f.name
                and f.name.split(":")[1] in ("positions", "strips", "centers", "half_sizes", "mins",
                                             "vectors", "scalars", "text")}
        if data:
            out.setdefault(c.entity_path, set()).update(data)
    return out
