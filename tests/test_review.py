"""Reviewing runs in Rerun: every view of every kind's blueprint shows data of a real recording
of that kind (read back with rerun's RrdReader), and the blueprint's filter rules mean what
Rerun's documented rules say."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from comms.telemetry import blueprint as bp
from conftest import SCENARIOS, only_run_dir
from picket import kinds

IGD_JAM = '''
[[faults]]
kind = "jam"
center = [1.5, 3.0]
radius = 1.5
start = 2.0
end = 8.0
'''

#: (scenario, duration override s, extra TOML): one short recording per kind and law family
VARIANTS = {
    "intercept": ("eps_faults", None, ""),
    "siege": ("siege_pair", 4.0, ""),
    "igd": ("igd_k1", 12.0, IGD_JAM),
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


@pytest.mark.parametrize("variant", sorted(VARIANTS))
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
    names = " | ".join(v.name for v in views)
    for want in {"intercept": ["Laws", "Belief age", "W and margin", "Links by state", "Events"],
                 "siege": ["Laws", "W and margin"], "igd": ["IGD mode", "Payoff", "Links by state"],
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
