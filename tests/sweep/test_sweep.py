"""The experiment runner: resumable, failures recorded, bad files rejected."""

import json
import os
import signal
import time

import pytest
from conftest import ROOT, procs_mentioning, wait_gone

SMOKE = ROOT / "experiments" / "smoke.toml"

PLUGIN = '''
class Good:
    def __init__(self, ctx):
        self.ctx = ctx
    def act(self, obs):
        return (0.0, -self.ctx.v_i)

class Broken:
    def __init__(self, ctx):
        pass
    def act(self, obs):
        raise RuntimeError("this adversary is broken")

class Unbuildable:
    def __init__(self, ctx):
        raise RuntimeError("this adversary cannot be built")
    def act(self, obs):
        return (0.0, 0.0)
'''


@pytest.mark.slow  # the full tier only; the default tier: a sweep re-run reuses its finished rows
# (test_sweep_identity), a Ctrl-C of picket run (test_e2e)
def test_interrupted_and_resumed_sweep_gives_the_same_table(cli, tmp_path):
    """Ctrl-C, then kill -9, then a resume: the same table as an uninterrupted sweep, and no finished
    run is run again."""
    ref = cli.run("sweep", str(SMOKE), "--out", str(tmp_path / "a"), "--jobs", "2", timeout=300)
    assert ref.returncode == 0, ref.stderr
    sd = tmp_path / "b" / "smoke"
    p = cli.start("sweep", str(SMOKE), "--out", str(tmp_path / "b"), "--jobs", "1")
    deadline = time.monotonic() + 120
    while True:  # interrupt once the first run is in the table
        f = sd / "results.csv"
        if f.exists() and len(f.read_text().splitlines()) >= 2:
            break
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.05)
    os.kill(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    partial = (sd / "results.csv").read_text().splitlines()
    assert 2 <= len(partial) < 7
    done_before = {ln.split(",")[0] for ln in partial[1:]}
    # then kill -9 of the sweep itself once one more run is in the table: its running run dies with
    # it (no orphan), and the table on disk is whole
    p = cli.start("sweep", str(SMOKE), "--out", str(tmp_path / "b"), "--jobs", "1")
    deadline = time.monotonic() + 120
    while len((sd / "results.csv").read_text().splitlines()) <= len(partial):
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.05)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(10)
    assert wait_gone(str(tmp_path / "b"), 3) == []
    killed = (sd / "results.csv").read_text().splitlines()
    assert len(partial) < len(killed) < 7 and killed[:len(partial)] == partial
    done_before |= {ln.split(",")[0] for ln in killed[1:]}
    r = cli.run("sweep", str(SMOKE), "--out", str(tmp_path / "b"), "--jobs", "2", timeout=300)
    assert r.returncode == 0, r.stderr
    a = (tmp_path / "a" / "smoke" / "results.csv").read_text()
    b = (sd / "results.csv").read_text()
    assert a == b and len(a.splitlines()) == 7
    assert (sd / "stats.csv").read_text() == (tmp_path / "a" / "smoke" / "stats.csv").read_text()
    # finished runs were not run again: their timings stayed out of the second pass
    timed = {ln.split(",")[0] for ln in (sd / "timings.csv").read_text().splitlines()[1:]}
    assert not (done_before & timed)
    for f in ("escape_rate.png", "margin.png", "report.md"):
        assert (sd / f).stat().st_size > 0
    assert wait_gone(str(tmp_path), 5) == []


@pytest.mark.slow  # the full tier only; a plug-in that fails a run: test_hardening
def test_failed_run_is_recorded_and_does_not_stop_the_sweep(cli, tmp_path):
    (tmp_path / "adv.py").write_text(PLUGIN)
    exp = tmp_path / "exp.toml"
    exp.write_text(f'''
name = "fails"
scenario = "{ROOT / "scenarios" / "eps_straight.toml"}"
seeds = 1
telemetry = false
[base]
intruders = [{{ policy = "plugin", plugin = "{tmp_path / "adv.py"}", plugin_class = "Good", \
v_max = 4.2, start = [7.0, 9.0] }}]
[grid]
"intruders[0].plugin_class" = ["Good", "Broken"]
''')
    r = cli.run("sweep", str(exp), "--out", str(tmp_path / "o"), timeout=300)
    assert r.returncode == 0, r.stderr
    import csv

    rows = list(csv.DictReader(open(tmp_path / "o" / "fails" / "results.csv")))
    st = {r["point"]: (r["status"], r["reason"]) for r in rows}
    assert st['{"intruders[0].plugin_class": "Good"}'] == ("finished", "")
    status, reason = st['{"intruders[0].plugin_class": "Broken"}']
    assert status == "failed" and "x1's policy failed on" in reason  # it raised every tick
    rep = (tmp_path / "o" / "fails" / "report.md").read_text()
    assert "## Failed runs" in rep
    # a plug-in that cannot even be built is bad input: the sweep refuses it before any run
    exp.write_text(exp.read_text().replace('"Broken"]', '"Unbuildable"]'))
    r = cli.run("sweep", str(exp), "--out", str(tmp_path / "o2"), timeout=300)
    assert r.returncode == 2 and "Unbuildable" in r.stderr and "cannot be built" in r.stderr, r.stderr


def test_bad_experiment_files_exit_2(cli, tmp_path):
    cases = {
        "unknown key": ('name = "x"\nscenario = "S"\nseedz = 3\n', "seedz: unknown key"),
        "bad grid path": ('name = "x"\nscenario = "S"\n[grid]\n"robots..k" = [1]\n', "bad parameter path"),
        "bad grid value": ('name = "x"\nscenario = "S"\n[grid]\n"robots.k" = [1, 3]\n', "robots.k: must be < n/2"),
        "empty grid list": ('name = "x"\nscenario = "S"\n[grid]\n"robots.k" = []\n', "grid.robots.k"),
        "missing scenario": ('name = "x"\nscenario = "nowhere.toml"\n', "scenario: file not found"),
        "robustness of a kind with no exact form": (
            'name = "x"\nscenario = "S"\n[robustness]\nfast = {"robots.v_max" = 3.3}\n',
            "robustness: only for the kinds with an exact expectation (igd)"),
    }
    for what, (text, expect) in cases.items():
        p = tmp_path / f"{what.replace(' ', '_')}.toml"
        p.write_text(text.replace('"S"', f'"{ROOT / "scenarios" / "eps_straight.toml"}"'))
        r = cli.run("sweep", str(p), "--out", str(tmp_path / "o"), timeout=60)
        assert r.returncode == 2, (what, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0], (what, r.stderr)


def test_nav_experiment_file_runs_at_reduced_size(cli, tmp_path):
    """Issue #6's random-field experiment, 1 seed a point, 20-s missions, in-process: every run
    finishes, the rows are nav rows, the report has the collision table and figure. Without its
    dt/5 and dt/25 rows, which nothing here reads (test_sweep_identity checks dt_factors)."""
    import csv

    name = "nav_random_fields"
    text = (ROOT / "experiments" / f"{name}.toml").read_text()
    assert "\ndt_factors = [5, 25]\n" in text
    text = text.replace("\ndt_factors = [5, 25]\n", "\n").replace('scenario = "../', f'scenario = "{ROOT}/')
    exp = tmp_path / "exp" / f"{name}.toml"
    exp.parent.mkdir()
    exp.write_text(text)
    r = cli.run("sweep", str(exp), "--out", str(tmp_path), "--jobs", "2",
                "--seeds", "1", "--set", "duration=20", timeout=600)
    assert r.returncode == 0, r.stderr
    sd = tmp_path / name
    rows = list(csv.DictReader(open(sd / "results.csv")))
    assert len(rows) == 6 and all(x["status"] == "finished" and x["kind"] == "nav" for x in rows)
    assert {json.loads(x["point"])["robots.law"] for x in rows} == {"pesa", "mpesa", "trap"}
    assert all(x["gap_condition"] == "True" and int(x["switching_steps"]) > 0 for x in rows)
    rep = (sd / "report.md").read_text()
    assert "| runs with a collision |" in rep and "![collisions](collisions.png)" in rep
    assert (sd / "collisions.png").stat().st_size > 0
    stats = list(csv.DictReader(open(sd / "stats.csv")))
    assert all(s["claim_rate_n"] == "1" and s["collision_rate_n"] == "1" for s in stats)


def test_inprocess_runs_fork_from_warm_workers_with_timeouts_and_no_orphans(cli, tmp_path):
    """In-process runs are forked by a warm worker per job (launch_scripts/run/zygote.py): a forked
    run gives the row of a freshly started engine, the timeout still ends a run, and a kill -9 of
    the sweep takes its workers and their running run with it."""
    import csv
    import subprocess
    import sys

    exp = tmp_path / "warm.toml"
    exp.write_text(f'''
name = "warm"
scenario = "{ROOT / "scenarios" / "igd_k0.toml"}"
seeds = 2
telemetry = false
engine = "inprocess"
timeout = 2.0
[base]
runtime = {{ stop_when_done = false }}
[grid]
duration = [6.0, 900.0]
''')
    r = cli.run("sweep", str(exp), "--out", str(tmp_path / "a"), "--jobs", "2", timeout=120)
    assert r.returncode == 0, r.stderr
    sd = tmp_path / "a" / "warm"
    rows = list(csv.DictReader(open(sd / "results.csv")))
    st = sorted((json.loads(x["point"])["duration"], x["status"], x["reason"]) for x in rows)
    assert st == [(6.0, "finished", ""), (6.0, "finished", ""),
                  (900.0, "failed", "timeout after 2.0 s"), (900.0, "failed", "timeout after 2.0 s")]
    assert wait_gone(str(tmp_path), 5) == []
    short = next(x for x in rows if x["status"] == "finished")
    man = json.loads((sd / "manifest.json").read_text())
    cfg = sd / next(p["cfg"] for p in man["points"] if p["point"] == json.loads(short["point"]))
    fresh = subprocess.run([sys.executable, "-m", "launch_scripts.run.engine", str(cfg), "--seed", short["seed"],
                            "--out", str(tmp_path / "fresh"), "--run-id", "x"], cwd=ROOT, timeout=60)
    assert fresh.returncode == 0
    assert json.loads((tmp_path / "fresh" / "x" / "summary.json").read_text())["trajectory_digest"] == short["digest"]
    # kill -9 of the sweep while a forked run is going: nothing of it stays
    p = cli.start("sweep", str(exp), "--out", str(tmp_path / "b"), "--jobs", "1", "--set", "duration=900")
    deadline = time.monotonic() + 60
    while not list((tmp_path / "b").glob("warm/runs/*/engine.stderr")):
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.05)
    assert len(procs_mentioning(str(tmp_path / "b"))) >= 3  # the sweep, its worker, the forked run
    os.kill(p.pid, signal.SIGKILL)
    p.wait(10)
    assert wait_gone(str(tmp_path / "b"), 3) == []


def test_compare_metrics_pairs_two_sweeps_by_seed(cli, tmp_path):
    """``picket compare --metrics A B``: per point and metric, A, B and A − B paired by seed, over
    the seeds both have. Four shared seeds; A detects at 3 of them, B at 1, discordant pairs 2–0:
    +50 pp, McNemar's exact p = 0.5 (B's fifth seed is left out of its rate too)."""
    from launch_scripts.sweep import table as T

    def rows(detected):
        out = []
        for seed, d in enumerate(detected):
            r = {c: "" for c in T.columns("igd")}
            r.update(run_id=f"x-s{seed}", point='{"robots.policy": "igd"}', seed=seed, status="finished", kind="igd",
                     appeared=1, detected=int(d), missed=1 - int(d), epochs_ended=10, co_locations=seed)
            out.append(r)
        return out

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    T.write_csv(a, rows([1, 1, 1, 0]), T.columns("igd"))
    T.write_csv(b, rows([1, 0, 0, 0, 1]), T.columns("igd"))  # seed 4: not in A, not counted
    r = cli.run("compare", "--metrics", str(a), str(b), timeout=60)
    assert r.returncode == 0, r.stderr
    det = next(x for x in r.stdout.splitlines() if "| detection rate |" in x)
    assert "| 3/4 = 75.0 % (" in det and "| 1/4 = 25.0 % (" in det and "+50.0 pp" in det and ", 4 |" in det
    assert "| 0.5 (mcnemar) | no difference shown |" in det
    co = next(x for x in r.stdout.splitlines() if "two robots on one cell" in x)
    assert "0.150 (" in co and "+0 (+0 to +0), 4" in co  # co-locations 0..3 of 10 epochs in both
    r = cli.run("compare", "--metrics", str(a), str(tmp_path / "none.csv"), timeout=60)
    assert r.returncode == 2 and "neither a sweep directory nor a results CSV" in r.stderr
