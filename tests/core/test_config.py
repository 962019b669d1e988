"""Bad scenarios: one clear line naming the field, exit 2, no process left behind."""

from pathlib import Path

import pytest
from conftest import SCENARIOS, procs_mentioning

from picket.config import ConfigError
from picket.scenarios.load import parse

GOOD = (SCENARIOS / "eps_straight.toml").read_text()


def variant(tmp_path: Path, old: str, new: str, name: str = "bad.toml") -> Path:
    assert old in GOOD
    p = tmp_path / name
    p.write_text(GOOD.replace(old, new, 1))
    return p


BAD = [
    ("unknown key", "n = 5\n", "n = 5\nspeed = 3\n", "robots.speed: unknown key"),
    ("k >= n/2", "k = 1\n", "k = 3\n", "robots.k: must be < n/2"),
    ("robot speed <= 0", "v_max = 3.0", "v_max = 0.0", "robots.v_max: must be > 0"),
    ("intruder speed <= 0", "v_max = 4.2", "v_max = -1.0", "intruders[0].v_max: must be > 0"),
    ("robots out of order", 'start = "even"', "start = [1.0, 5.0, 4.0, 12.0, 18.0]",
     "robots.start: robots out of order"),
    ("plug-in path missing", 'policy = "dash"', 'policy = "plugin"\nplugin = "nowhere/adv.py"\nplugin_class = "A"',
     "intruders[0].plugin: plug-in file not found"),
    ("unknown top-level key", "seed = 1\n", "seed = 1\nsede = 2\n", "sede: unknown key"),
    ("unknown law", 'law = "eps_simplified"', 'law = "nope"', "robots.law: unknown law"),
    ("wrong type", "n = 5", 'n = "five"', "robots.n: must be an integer"),
]


@pytest.mark.parametrize("what,old,new,expect", BAD, ids=[b[0] for b in BAD])
def test_bad_scenario_one_line_exit_2_no_process(tmp_path, cli, what, old, new, expect):
    bad = variant(tmp_path, old, new)
    out = tmp_path / "runs"
    r = cli.run("run", str(bad), "--out", str(out), timeout=60)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert expect in lines[0], lines[0]
    assert str(bad) in lines[0]
    assert not out.exists()  # nothing was started, nothing written
    assert procs_mentioning(str(tmp_path)) == []


def test_toml_syntax_error_and_missing_file(tmp_path, cli):
    p = tmp_path / "x.toml"
    p.write_text("name = \n")
    r = cli.run("validate", str(p), timeout=60)
    assert r.returncode == 2 and "TOML syntax error" in r.stderr
    r = cli.run("run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"), timeout=60)
    assert r.returncode == 2 and "file not found" in r.stderr


def test_config_errors_name_nested_fields():
    import tomllib

    d = tomllib.loads(GOOD)
    d["intruders"][0]["params"] = {}
    d["intruders"][0]["policy"] = "waypoints"
    with pytest.raises(ConfigError, match=r"^intruders\[0\]\.params\.points"):
        from picket.config import load
        from picket.scenarios.intercept import Scenario, check
        check(load(Scenario, d))
    d = tomllib.loads(GOOD)
    d["curve"]["kind"] = "spiral"
    with pytest.raises(ConfigError, match=r"^curve\.kind: must be one of"):
        parse(d)


def test_every_shipped_scenario_validates():
    from launch_scripts.run.launcher import validate_file

    files = sorted(SCENARIOS.glob("*.toml"))
    assert len(files) >= 10
    for f in files:
        validate_file(f)
