"""Reviewing runs in Rerun: every view of every kind's blueprint shows data of a real recording
of that kind (read back with rerun's RrdReader), and the blueprint's filter rules mean what
Rerun's documented rules say."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS, only_run_dir

from comms.telemetry import blueprint as bp
from picket import kinds

IGD_JAM = '''
[[faults]]
kind = "jam"
center = [1.5, 3.0]
radius = 1.5
start = 1.0
end = 5.0
'''

#: (scenario, duration override s, extra TOML): one short recording per kind and law family
VARIANTS = {
    "intercept": ("eps_faults", 3.0, ""),  # its faults act from 0.5 s to 1.5 s
    "siege": ("siege_pair", 2.5, ""),
    "igd": ("igd_k1", 8.0, IGD_JAM),
    "nav": ("nav_counterexample_pesa", 8.0, ""),
    "vff": ("vff_thesis", 3.0, ""),
}


def _record(cli, tmp_path: Path, name: str, duration: float | None, extra: str) -> Path:
    text = (SCENARIOS / f"{name}.toml").read_text()
    if duration is not None:
        text = re.sub(r"(?m)^duration\s*=.*$", f"duration = {duration}", text, count=1)
    sc = tmp_path / f"{name}.toml"
    sc.write_text(text + extra)
    out = tmp_path / "runs"
    r = cli.run("run", str(sc), "--out", str(out), timeout=240)
    assert r.returncode == 0, r.stderr
    return only_run_dir(out) / "recording.rrd"


def test_every_kind_has_a_variant():
    import tomllib

    covered = {tomllib.loads((SCENARIOS / f"{scen}.toml").read_text()).get("kind", "intercept")
               for scen, _, _ in VARIANTS.values()}
    assert {"intercept", *kinds.KINDS.names()} <= covered


@pytest.mark.parametrize("variant",
                         [pytest.param(v, marks=pytest.mark.slow) if v == "siege" else v for v in sorted(VARIANTS)])
def test_every_view_shows_data(cli, tmp_path, variant):
    rec = _record(cli, tmp_path, *VARIANTS[variant])
    views = bp.read_views(rec)
    assert len(views) >= 5, views
    data = bp.archetypes(rec)
    for v in views:
        shown = {e for e, arch in data.items() if bp.matches(v.contents, v.origin, e) and arch & set(bp.DRAWS[v.cls])}
        assert shown, f"{variant}: view {v.name!r} ({v.origin}, {v.contents}) shows no data"
        if v.name.startswith("r1: belief"):  # the truth beside what r1 believes and decides
            assert "/world/robots" in shown and any(e.startswith("/agents/r1/") for e in shown), shown
            if variant in ("intercept", "siege", "igd"):
                assert "/agents/r1/belief" in shown, shown
    names = " | ".join(v.name for v in views)
    for want in {"intercept": ["Laws", "Belief age", "W and margin", "Links by state", "Events"],
                 "siege": ["Laws", "W and margin"], "igd": ["IGD mode", "payoff", "Links by state"],
                 "nav": ["Clearance", "Minimum clearance", "step length"],
                 "vff": ["ψ", "d_min", "Clearance"]}[variant]:
        assert want in names, (want, names)
    beliefs = {e for e in data if re.fullmatch(r"/agents/r\d+/belief", e)}
    if variant in ("intercept", "siege", "igd"):
        assert beliefs, "the robots' beliefs are not in the recording"
        assert any(re.fullmatch(r"/agents/x\d+/(velocity|target)", e) for e in data), "no intruder decision"
        assert any(re.fullmatch(r"/agents/x\d+/decisions", e) for e in data), "no intruder decision text"


@pytest.mark.parametrize("rules,origin,path,want", [
    (["+ /world/**"], "/", "/world/robots", True),
    (["+ /world/**"], "/", "/world", True),
    (["+ /world/**"], "/", "/worldly", False),
    (["+ $origin/*/law"], "/agents", "/agents/r1/law", False),  # no mid-path wildcard
    (["+ $origin/**"], "/metrics/links", "/metrics/links/up", True),
    (["+ /world/**", "- /world/comms"], "/", "/world/comms", False),
    (["- /world/**", "+ /world/comms"], "/", "/world/comms", True),  # the more specific rule wins
    (["+ /a/**", "- /a/**"], "/", "/a/b", False),  # equally specific: the last wins
    (["/agents/r1/law"], "/", "/agents/r1/law", True),  # no sign: include
    ([], "/", "/world", False),
])
def test_filter_rules(rules, origin, path, want):
    assert bp.matches(rules, origin, path) is want


def test_framed_bounds_exact():
    maps = (bp.View("map", "m"),)
    (v,) = bp.framed(maps, np.asarray([[0.0, -1.0], [10.0, 4.0], [np.nan, 0.0]]), margin=0.1)
    assert v.bounds == (-1.0, 11.0, -2.0, 5.0)  # 10 % of the larger side (10 m) on every side


def test_blueprint_round_trip(tmp_path):
    """What build() sends is what read_views() reads back out of a file (RrdReader)."""
    import rerun as rr

    lay = bp.Layout((bp.View("map", "A", "/", ("+ /world/**", "- /world/comms"),
                             hide_labels=(("world/comms", "LineStrips2D"),), bounds=(0, 1, 0, 2)),
                     bp.View("map", "B", "/", ("+ /agents/r1/**",))),
                    (bp.View("series", "C", "/metrics", ("+ $origin/W/**",)), bp.View("text", "D", "/events")))
    rec = rr.RecordingStream("picket", recording_id="rt")
    path = tmp_path / "bp.rrd"
    rec.save(str(path))
    rec.send_blueprint(bp.build(lay))
    rec.log("world/robots", rr.Points2D([[0, 0]]))
    rec.flush()
    rec.disconnect()
    got = {v.name: v for v in bp.read_views(path)}
    assert set(got) == {"A", "B", "C", "D"}
    for v in lay.views():
        g = got[v.name]
        assert (g.cls, g.origin, [c.lstrip("+ ") for c in g.contents]) == \
            (v.cls, v.origin, [c.lstrip("+ ") for c in v.contents]), (g, v)
