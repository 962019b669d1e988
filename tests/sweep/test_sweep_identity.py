"""A sweep row is the run it claims to be: identities, overrides, engines, re-runs, recordings."""

import csv
import json
import stat

from conftest import ROOT, wait_gone

SMOKE = ROOT / "experiments" / "smoke.toml"


def _rows(sd):
    return list(csv.DictReader(open(sd / "results.csv", newline="")))


def test_a_set_override_and_an_engine_change_give_new_rows_never_the_old_ones(cli, tmp_path):
    out = tmp_path / "o"
    sd = out / "smoke"
    # 1 of smoke's 3 seeds: 2 rows (its two dropout points)
    base = ["sweep", str(SMOKE), "--out", str(out), "--jobs", "2", "--engine", "inprocess", "--seeds", "1"]
    r = cli.run(*base, timeout=300)
    assert r.returncode == 0, r.stderr
    a = _rows(sd)
    # ε does not enter the law: the same trajectories, but every margin moves by the change of ε
    r = cli.run(*base, "--set", "robots.eps=0.1", timeout=300)
    assert r.returncode == 0, r.stderr
    b = _rows(sd)
    assert len(b) == len(a) == 2 and not {x["run_id"] for x in a} & {x["run_id"] for x in b}
    assert [x["digest"] for x in a] == [x["digest"] for x in b]
    for x, y in zip(a, b):
        assert abs((float(x["min_margin"]) - 0.4) - float(y["min_margin"])) < 1e-9
    man = json.loads((sd / "manifest.json").read_text())
    assert man["sets"] == {"robots.eps": 0.1} and man["engine"] == "inprocess"
    assert "`--set robots.eps=0.1`" in (sd / "report.md").read_text()
    # a parameter of the motion: new rows with new digests
    r = cli.run(*base, "--set", "intruders[0].v_max=3.5", timeout=300)
    assert r.returncode == 0, r.stderr
    c = _rows(sd)
    assert not {x["digest"] for x in c} & {x["digest"] for x in a}
    # back to the file as given: the first rows again, reused (no run made), byte for byte
    r = cli.run(*base, timeout=300)
    assert r.returncode == 0, r.stderr
    assert _rows(sd) == a and len((sd / "timings.csv").read_text().splitlines()) == 1
    # the other engine: its own rows (its own identities), the same digests; `--set
    # telemetry.enabled=true` is honoured (a recording of every row) and changes no identity
    r = cli.run("sweep", str(SMOKE), "--out", str(out), "--jobs", "2", "--engine", "processes", "--seeds", "1",
                "--set", "telemetry.enabled=true", timeout=300)
    assert r.returncode == 0, r.stderr
    p = _rows(sd)
    assert {x["engine"] for x in p} == {"processes"} and len(p) == 2
    assert [x["digest"] for x in p] == [x["digest"] for x in a]
    assert [x["run_id"] for x in p] == [x["run_id"] for x in a]
    assert not {x["identity"] for x in p} & {x["identity"] for x in a}
    assert all(x["recording"] == f"runs/{x['run_id']}/recording.rrd" and (sd / x["recording"]).is_file() for x in p)
    # results are for the group to read
    for f in ("results.csv", "stats.csv", "report.md", "manifest.json"):
        assert stat.S_IMODE((sd / f).stat().st_mode) & 0o044 == 0o044, f
    assert wait_gone(str(tmp_path), 5) == []


def test_rerun_reproduces_a_row_in_process_and_as_processes_and_says_when_it_does_not(cli, tmp_path):
    out = tmp_path / "o"
    sd = out / "smoke"
    r = cli.run("sweep", str(SMOKE), "--out", str(out), "--engine", "inprocess", "--jobs", "2",
                "--record-when", "escaped", "--format", "csv,parquet", timeout=300)
    assert r.returncode == 0, r.stderr
    rows = _rows(sd)
    row = rows[1]
    for engine in ("inprocess", "processes"):
        r = cli.run("rerun", str(sd), row["run_id"], "--engine", engine, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        lines = r.stdout.splitlines()
        assert lines[0].endswith(row["digest"]) and lines[1].endswith(row["digest"]) and "same digest" in lines[2]
    # the rows that escaped were re-run as processes with a recording of the same digest
    esc = [x for x in rows if int(x["escapes"] or 0) > 0]
    assert esc and all(x["recording"] == f"recorded/{x['run_id']}/recording.rrd" for x in esc)
    assert all(not x["recording"] for x in rows if x not in esc)
    assert all((sd / x["recording"]).stat().st_size > 0 for x in esc)
    rec = list(csv.DictReader(open(sd / "recordings.csv")))
    assert sorted(x["run_id"] for x in rec) == sorted(x["run_id"] for x in esc)
    assert all(x["same_digest"] == "True" for x in rec)
    # the Parquet table holds the same rows, typed
    import pandas as pd

    df = pd.read_parquet(sd / "results.parquet")
    assert list(df["run_id"]) == [x["run_id"] for x in rows] and df["escapes"].dtype.kind in "if"
    # a tampered row: the re-run says so and exits 1
    text = (sd / "results.csv").read_text().replace(row["digest"], "f" * 64)
    (sd / "results.csv").write_text(text)
    r = cli.run("rerun", str(sd), row["run_id"], timeout=120)
    assert r.returncode == 1 and "DIGESTS DIFFER" in r.stdout
    r = cli.run("rerun", str(sd), "nope-00000000-s0", timeout=60)
    assert r.returncode == 2 and "no row" in r.stderr
    assert wait_gone(str(tmp_path), 5) == []


def test_dt_factors_check_every_verdict_at_finer_steps_on_the_first_seeds(cli, tmp_path):
    exp = tmp_path / "dtc.toml"
    exp.write_text(f'''
name = "dtc"
scenario = "{ROOT / "scenarios" / "eps_straight.toml"}"
seeds = 3
telemetry = false
engine = "inprocess"
dt_factors = [5]
dt_seeds = 2
[base]
robots = {{ start = "random" }}
intruders = [{{ policy = "dash", v_max = 4.2, start = "random" }}]
[grid]
"robots.law" = ["eps_simplified", "balanced"]
[[compare]]
key = "robots.law"
a = "balanced"
b = "eps_simplified"
''')
    r = cli.run("sweep", str(exp), "--out", str(tmp_path / "o"), "--jobs", "2", timeout=300)
    assert r.returncode == 0, r.stderr
    sd = tmp_path / "o" / "dtc"
    assert len(_rows(sd)) == 6
    fine = list(csv.DictReader(open(sd / "dt_results.csv")))
    assert len(fine) == 4 and {x["dt_factor"] for x in fine} == {"5"} and {x["dt"] for x in fine} == {"0.01"}
    dtc = list(csv.DictReader(open(sd / "dt_convergence.csv")))
    esc = [x for x in dtc if x["metric"] == "escape_rate"]
    assert len(esc) == 2 and all(x["n"] == "2" for x in esc)
    for x in esc:  # flips counted from the rows themselves
        p = json.loads(x["point"])
        by = {(int(y["seed"]), f): int(y["escapes"]) > 0 for f, rows in (("1", _rows(sd)), ("5", fine))
              for y in rows if json.loads(y["point"]) == p}
        assert int(x["flips"]) == sum(by[(s, "1")] != by[(s, "5")] for s in (0, 1))
    rep = (sd / "report.md").read_text()
    assert "## Verdicts against dt" in rep and "## Comparisons" in rep and "robot starts" in rep
    cmp = list(csv.DictReader(open(sd / "compare.csv")))
    assert any(x["metric"] == "escape_rate" and x["paired"] == "True" and x["pairs"] == "3" for x in cmp)


def test_every_spelling_of_telemetry_enabled_decides_the_recording():
    from types import SimpleNamespace

    from launch_scripts.sweep.runner import _record_asked

    ex = SimpleNamespace(telemetry=False, base={})
    assert _record_asked(ex, None) is False
    assert _record_asked(ex, {"telemetry.enabled": True}) is True
    assert _record_asked(ex, {"telemetry": {"enabled": True}}) is True
    assert _record_asked(SimpleNamespace(telemetry=False, base={"telemetry": {"enabled": True}}), None) is True
    on = SimpleNamespace(telemetry=True, base={"telemetry": {"enabled": True}})
    assert _record_asked(on, {"telemetry.enabled": False}) is False  # --set wins over the file


def test_results_are_group_readable_and_the_run_key_is_the_owners(tmp_path):
    import stat

    from picket import runinfo

    runinfo.write_json_atomic(tmp_path / "summary.json", {"a": 1})
    runinfo.write_text_atomic(tmp_path / "report.md", "x\n")
    for f in ("summary.json", "report.md"):
        assert stat.S_IMODE((tmp_path / f).stat().st_mode) & 0o044 == 0o044, f
    runinfo.create_key(tmp_path)
    assert stat.S_IMODE((tmp_path / runinfo.KEY).stat().st_mode) == 0o600
