"""IGD in the runtime: the world, the agents, the game modes under faults."""

import json
import re

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS, run_scenario

from launch_scripts.run.engine import run_inprocess
from picket.scenarios import load as S


def igd(**over):
    d = {"kind": "igd", "name": "t", "duration": 40.0, "intruders": [{"appear_min": 1e3, "appear_max": 1e3}]}
    for k, v in over.items():
        d[k] = v
    return S.resolve(S.parse(d))


def nodes_of(sc):
    """Run in-process and return the robot nodes too."""
    import launch_scripts.run.engine as E
    from agents.igd.robot import IgdRobotNode

    made = []
    orig = IgdRobotNode.__init__

    def init(self, *a, **k):
        orig(self, *a, **k)
        made.append(self)

    IgdRobotNode.__init__ = init
    try:
        r = E.run_inprocess(sc)
    finally:
        IgdRobotNode.__init__ = orig
    return r, made


def _identical_joint_actions(sc, n):
    """Every epoch at which members of one component all held each other's snapshots of the
    epoch's first tick: they computed the same joint action. Returns the robots and the number of
    such epochs that needed a relayed snapshot (a member out of another's range)."""
    _, robots = nodes_of(sc)
    ep = sc.epoch_ticks
    by = {r.i: r for r in robots}
    comps = [{t - t % ep: c for t, m, c in r.mode_log if m == "coop"} for r in robots]
    checked = relayed = 0
    for t0 in sorted(set().union(*comps)):
        for comp in {c.get(t0) for c in comps} - {None}:
            members = [by[q] for q in comp]
            if all(comps[q - 1].get(t0) == comp and t0 in by[q].joint_log for q in comp):
                assert all(m.joint_log[t0] == members[0].joint_log[t0] for m in members), (t0, comp)
                assert set(members[0].joint_log[t0]) == set(comp)
                checked += 1
                relayed += all(t0 in m.multi_hop for m in members)
    n_epochs = len(robots[0].mode_log)
    assert checked >= n_epochs // 2, (checked, n_epochs)
    return robots, relayed


def test_clique_members_compute_identical_joint_actions():
    """Robots starting on cells 0, 1, 3 (distances a, a, 2R: all in range): at every epoch the
    members of one component held each other's data of the epoch, they computed the same joint
    action."""
    robots, _ = _identical_joint_actions(igd(robots={"start": [0, 1, 3]}, duration=24.0), 3)
    assert all(r.relayed_frames > 0 for r in robots)


def test_multi_hop_component_computes_identical_joint_actions_by_relaying():
    """The diagonal formation of k = 1 (6 robots, links at exactly 2R make chains): members out of
    each other's range get the epoch's snapshots relayed, and all compute the same joint action."""
    sc = igd(corridor={"R": 1.0, "k": 1}, duration=40.0)
    assert sc.relay_ticks == 4 and sc.epoch_ticks == 4 + sc.move_ticks
    robots, relayed = _identical_joint_actions(sc, 6)
    assert relayed >= 3  # epochs whose component was multi-hop


def test_partition_each_side_plays_on_its_own():
    sc = igd(robots={"start": [0, 1, 3]}, faults=[{"kind": "partition", "groups": [["r1"], ["r2", "r3"]]}],
             duration=12.0)
    _, robots = nodes_of(sc)
    for _t, mode, comp in robots[0].mode_log[1:]:
        assert comp == (1,) and mode in ("noncoop", "absent")
    for r in robots[1:]:
        assert all(1 not in comp for _, _, comp in r.mode_log[1:])


@pytest.mark.parametrize("fault", [{"kind": "drop", "p": 1.0},
                                   {"kind": "jam", "center": [2.1, 2.1], "radius": 10.0}])
def test_total_loss_switches_to_noncoop_within_link_timeout_and_back(fault):
    """p = 1, or one jammer over everyone, from 10 s to 24 s."""
    sc = igd(robots={"start": [0, 1, 3]}, faults=[{**fault, "start": 10.0, "end": 24.0}], duration=40.0)
    _, robots = nodes_of(sc)
    ep = sc.epoch
    timeout = sc.robots.link_timeout_epochs * ep
    for r in robots:
        log = [(t * sc.dt, m) for t, m, _ in r.mode_log]
        assert all(m != "coop" for t, m in log if 10.0 + timeout + 1e-9 < t < 24.0)
        assert any(m == "coop" for t, m in log if t < 10.0)
        back = [t for t, m in log if t >= 24.0 and m == "coop"]
        assert back, r.name  # cooperative again once the links are back


def test_killed_teammates_cells_are_taken_over_one_robot_alone_scans_everything():
    sc = igd(faults=[{"kind": "kill", "node": "r2", "start": 4.0}, {"kind": "kill", "node": "r3", "start": 4.0}],
             duration=80.0)
    r = run_inprocess(sc)
    assert r["killed"] == {"r2": 80, "r3": 80}
    after = [p for p in r["periods"] if p["end"] > 4.0 + 1e-9]
    assert len(after) >= 2  # r1 alone completes monitoring periods: every cell scanned, again and again
    assert r["cells"]["last_by"] == [1] * 9  # the dead robots' cells too, last scanned by r1
    # r1 stands on the dead robots' cells, but a killed robot is not counted as on its cell
    assert r["epochs_ended"] == sc.ticks // sc.epoch_ticks and r["co_locations"] == 0
    scans = [e for e in r["events"] if e["type"] == "scan" and e["tick"] > 80]
    assert {e["robot"] for e in scans} == {1} and {e["cell"] for e in scans} == set(range(9))


def test_detection_is_continuous_between_ticks():
    from world.igd.sim import IgdWorldCore

    sc = igd(robots={"start": [4, 0, 8]},
             intruders=[{"kind": "hider", "v": 12.0, "appear_min": 0.0, "appear_max": 0.0}], dt=0.5)
    core = IgdWorldCore(sc)
    c = core.c
    mid = c.centre(4)
    # a fast intruder crossing near robot 1 inside one step: from 3 m left to 3 m right, 0.5 R off
    core.intr[0].status, core.intr[0].xy, core.intr[0].appeared = "active", mid + [-3.0, 0.5], 0.0
    ev = [e for e in core.step(np.zeros((3, 2)), np.array([[12.0, 0.0]])) if e["type"] not in ("scan", "period_end")]
    assert [e["type"] for e in ev] == ["detection"] and ev[0]["robot"] == 1
    assert 0.0 < ev[0]["time"] < sc.dt


@pytest.mark.slow  # the full tier only; igd_k1 as processes: test_e2e; its recording: test_review
def test_igd_multiprocess_matches_the_engine_and_records(cli, tmp_path):
    path = SCENARIOS / "igd_k0.toml"
    run_dir, s = run_scenario(cli, tmp_path, path, timeout=180)
    ref = run_inprocess(S.resolve(S.read(path)))
    assert s["trajectory_digest"] == ref["digest"]
    assert s["igd"]["intruders"][0]["status"] == ref["intruders"][0]["status"]
    from comms import telemetry

    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    ents = telemetry.read_entities(run_dir / "recording.rrd")
    for e in ("/world/cells", "/world/robots", "/agents/r1/mode", "/agents/r1/payoff", "/world/sensing",
              "/world/comms", "/world/intruder_paths"):
        assert ents.get(e, 0) > 0, e
    # the comms graph: r1-r2 and r2-r3 in range (diagonal neighbours at exactly 2R), r1-r3 not
    lv = s["link_view"]
    assert lv["r1->r2"].get("up", 0) > 0 and lv["r1->r3"].get("range", 0) > 0


def test_poisson_deployment_wander_line_diagonal_then_the_game():
    """7.1.1 / eq. 7.17 / Prop. 7.1: from a Poisson drop the robots wander until all are connected,
    form the line perpendicular to ∂L1, step to the diagonal formation, and play from there."""
    for k, seed in ((0, 0), (1, 2)):
        sc = S.resolve(S.parse({"kind": "igd", "name": "t", "duration": 40.0, "corridor": {"R": 1.0, "k": k},
                                "robots": {"deployment": "poisson"},
                                "intruders": [{"appear_min": 1e3, "appear_max": 1e3}]}), seed)
        c = sc.corridor.build()
        assert tuple(sc.robots.start) != tuple(c.formation(sc.n_robots))
        res, robots = nodes_of(sc)
        order = {"wander": 0, "line": 1, "diagonal": 2}
        for r in robots:
            phases = [p for _, p in r.deploy_log]
            assert phases[0] == "wander" and phases[-1] == "diagonal" and "line" in phases
            assert [order[p] for p in phases] == sorted(order[p] for p in phases)
            assert r.deployed_at is not None
            first_game = next(t for t, m, _ in r.mode_log if m != "deploy")
            assert first_game == r.deployed_at
        # all start the game at one epoch, every robot on its diagonal cell
        ep = sc.epoch_ticks
        assert len({r.deployed_at // ep for r in robots}) == 1
        assert sorted(r.slots[r.i] for r in robots) == list(range(sc.n_robots))
        assert all(r.slots == robots[0].slots for r in robots)
        t_game = robots[0].deployed_at // ep * ep
        for r in robots:
            assert [t for t, _ in r.deploy_log][-1] == t_game - ep
        assert res["periods"]  # and the game then scans the whole corridor


def _drive_intruder(sc, robots_xy, ticks):
    """Step an IGD intruder node alone: feed it the world's frames, integrate its commands."""
    from agents.igd.intruder import IgdIntruderNode
    from comms.mavlink import mav

    node = IgdIntruderNode(sc, "t", 1)
    pos, path = None, []
    for t in range(ticks):
        msgs = [mav.MAVLink_picket_tick_message(t, int(round(t * sc.dt * 1e6)), 1, 0)]
        msgs += [mav.MAVLink_robot_truth_message(t, i + 1, mav.PICKET_NODE_ALIVE, 0.0, float(x), float(y))
                 for i, (x, y) in enumerate(robots_xy)]
        if pos is not None:
            msgs.append(mav.MAVLink_intruder_sighting_message(t, 1, mav.PICKET_NODE_ALIVE, float(pos[0]),
                                                               float(pos[1]), 0.0, 0.0))
        out = node.on_obs(msgs)[0][1]
        for m in out:
            if m.get_type() == "INTRUDER_ENTRY":
                pos = np.array([m.x, m.y])
                path.append(pos.copy())
            elif m.get_type() == "VELOCITY_CMD" and pos is not None:
                pos = pos + np.array([m.vx, m.vy]) * sc.dt
        if pos is not None:
            path.append(pos.copy())
    return np.array(path)


def test_scripted_and_plugin_igd_intruders(tmp_path):
    """Other intruder policies stay selectable: a scripted intruder enters at its first waypoint,
    visits the others in order at v_I, then crosses; a plug-in chooses its entry and moves."""
    wps = [[1.0, 0.0], [1.0, 1.0], [3.0, 2.0]]
    sc = igd(intruders=[{"policy": "scripted", "waypoints": wps, "v": 2.0, "appear_min": 0.0, "appear_max": 0.0}])
    path = _drive_intruder(sc, [(9.0, 9.0)] * 3, 80)
    assert np.allclose(path[0], wps[0])
    hits = [int(np.argmin(np.hypot(*(path - w).T))) for w in wps]
    assert hits == sorted(hits) and all(np.min(np.hypot(*(path - w).T)) < 2.0 * sc.dt + 1e-9 for w in wps)
    speeds = np.hypot(*np.diff(path, axis=0).T) / sc.dt
    assert np.all(speeds <= 2.0 + 1e-9)
    assert path[-1][1] > 2.0 + 1.0 and abs(path[-1][0] - 3.0) < 1e-9  # then straight on to ∂L2
    # the plug-in (scenarios/plugins/igd_zigzag.py): its own entry, in a real run
    sc = S.resolve(S.read(SCENARIOS / "igd_plugin.toml"), None, SCENARIOS)
    r = run_inprocess(sc)
    ev = [e for e in r["events"] if e["type"] == "intruder_appears"]
    assert len(ev) == 1 and ev[0]["y"] == 0.0
    assert r["intruders"][0]["status"] in ("detected", "escaped")
    # a missing plug-in file is a clear error naming the field
    from picket.config import ConfigError

    bad = tmp_path / "bad.toml"
    bad.write_text((SCENARIOS / "igd_plugin.toml").read_text().replace("plugins/igd_zigzag.py", "nope.py"))
    with pytest.raises(ConfigError, match=r"intruders\[0\]\.plugin"):
        S.read(bad)


def test_link_loss_from_mavlink_sequence_gaps():
    """Link state from the received frames: the gaps in a teammate's MAVLink sequence numbers count
    the frames the link lost — the same number the link layer dropped (sweeping robots of rows 0 and
    1 stay in range all mission, so every loss is the injected dropout; trailing losses unseen)."""
    sc = igd(robots={"policy": "sweep"}, faults=[{"kind": "drop", "p": 0.5}], duration=30.0)
    r, robots = nodes_of(sc)
    r1 = robots[0]
    cnt = r["links"]["r1"]["links_in"]["r2"]
    dropped = sum(cnt["dropped"].values())
    assert set(cnt["dropped"]) == {"drop"} and dropped > 0.4 * (dropped + cnt["delivered"])
    assert dropped - 5 <= r1.seq_gaps[2] <= dropped
    assert r1.frames_in[2] == cnt["delivered"]
    assert abs(r1.result()["link_loss"]["r2"] - 0.5) < 0.05


def test_noncoop_prediction_of_a_teammate_is_what_it_computes_for_itself():
    """Alg. 7.1 step 4: r1's prediction of r2 is built by the rule r2 applies to itself
    (game.knowledge), so given the same data they agree: the same μ2 / μ3 sets, last-scan times,
    positions, payoffs and move. (The prediction once counted r2's own scans in μ3 too: μ3 = 0 on
    cells 4 and 5 below, where r2 itself has μ3 = 1.)"""
    import math

    from agents.igd.game import best_response, payoffs, predicted_targets
    from agents.igd.robot import IgdRobotNode

    sc = igd(robots={"start": [0, 4, 8]})
    c = sc.corridor.build()
    ri, rj = IgdRobotNode(sc, "t", 1), IgdRobotNode(sc, "t", 2)
    never = np.full(c.n_cells, -math.inf)
    r3_last = never.copy()
    r3_last[[7, 8]] = [4.0, 6.0]
    for r in (ri, rj):  # both hold the same record of r3, on cell 8, having scanned 7 and 8
        r.team[3].cell, r.team[3].own, r.team[3].known, r.team[3].last_scan = 8, {7, 8}, {7, 8}, r3_last.copy()
        for tm in r.team.values():  # and know where everyone is (records of tick 0)
            tm.cell_tick = 0
    ri.mine, ri.known = {0, 1}, {0, 1}
    ri.last_scan[[0, 1]] = [2.0, 5.5]
    rj.mine, rj.known = {4, 5}, {4, 5, 7, 8}
    rj.last_scan[[4, 5]] = [3.0, 5.0]
    kn_i = ri._knowledge()  # r1 merges what it heard into its known set: that is what it shares
    ri.team[2].own, ri.team[2].known, ri.team[2].last_scan = set(rj.mine), set(rj.known), rj.last_scan.copy()
    rj.team[1].known, rj.team[1].last_scan = set(ri.known), ri.last_scan.copy()
    view, kn_j = ri._view_of(2, kn_i), rj._knowledge()
    assert (view.me, view.mine, view.team, view.positions) == (kn_j.me, kn_j.mine, kn_j.team, kn_j.positions)
    assert view.mine == {4, 5} and view.team == {0, 1, 7, 8} and view.positions == {1: 0, 2: 4, 3: 8}
    assert np.array_equal(view.last_scan, kn_j.last_scan)
    u = payoffs(c, kn_j, 8.0, sc.robots.lam)
    assert payoffs(c, view, 8.0, sc.robots.lam) == u
    assert predicted_targets(c, 1, {2: view}, 8.0, sc.robots.lam)[2] == c.move_target(4, best_response(u))


def test_both_methods_give_the_hider_the_same_deadline():
    """The hider's default deadline is one sweep period of the baseline, 8.0 s, whichever method
    plays and whatever the epoch's consensus round (it was the method's own epoch: 8.2 s for IGD at
    k = 0, 8.8 s at k = 1). A hider that no robot reaches is missed at the same tick under both."""
    from world.igd.sim import IgdWorldCore

    hider = [{"kind": "hider", "appear_min": 0.0, "appear_max": 0.0}]
    for k in (0, 1):
        missed = {}
        for policy in ("igd", "sweep"):
            for shift in (0, 1, -1):
                sc = igd(corridor={"R": 1.0, "k": k}, robots={"policy": policy, "epoch_shift": shift}, intruders=hider)
                assert sc.deadline(0) == sc.sweep_period == pytest.approx(8.0), (k, policy, shift)
            core = IgdWorldCore(sc)
            assert core.place(0, tuple(core.c.centre(2)))  # cell 2: more than R from every start cell
            while core.intr[0].status == "active":
                ev = core.step(np.zeros((core.n, 2)), np.zeros((1, 2)))
            missed[policy] = [e["tick"] for e in ev if e["type"] == "hider_missed"]
        assert missed["igd"] == missed["sweep"] == [161], (k, missed)
    assert igd(intruders=[{**hider[0], "deadline": 3.0}]).deadline(0) == 3.0  # an explicit deadline stays


def test_more_robots_than_the_frames_hold_is_rejected():
    from picket.config import ConfigError

    with pytest.raises(ConfigError, match=r"robots\.n: must be <= 64"):
        igd(corridor={"R": 1.0, "k": 8}, robots={"n": 65})  # 144 cells: 65 fit


@pytest.mark.parametrize("key,value", [("deadline", -1.0), ("appear_min", -0.5)])
def test_negative_intruder_times_are_rejected_naming_the_field(key, value):
    from picket.config import ConfigError

    with pytest.raises(ConfigError, match=rf"intruders\[0\]\.{key}: must be >= 0"):
        igd(intruders=[{"kind": "hider", key: value}])


#: every IGD experiment file
IGD_EXPERIMENTS = sorted(p.stem for p in (ROOT / "experiments").glob("igd_*.toml"))


def _without_robustness(name, tmp_path):
    """A copy of experiments/<name>.toml without its [robustness] table (exact replays of the
    headline, no rows), its scenario path absolute."""
    text = (ROOT / "experiments" / f"{name}.toml").read_text()
    if "\n[robustness]" in text:
        head, tail = text.split("\n[robustness]", 1)
        rest = tail.split("\n[", 1)
        text = head + ("\n[" + rest[1] if len(rest) > 1 else "\n")
    text = text.replace('scenario = "../', f'scenario = "{ROOT}/')
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def _two_perturbations(name, tmp_path):
    """experiments/<name>.toml as shipped, but with two of its [robustness] perturbations (each
    one is an exact replay of every point: the suite's time), its scenario path absolute."""
    text = (ROOT / "experiments" / f"{name}.toml").read_text().replace('scenario = "../', f'scenario = "{ROOT}/')
    if "\n[robustness]" in text:
        head, tail = text.split("\n[robustness]\n", 1)
        keep = [ln for ln in tail.splitlines() if ln.startswith(('"epoch +1 tick"', '"ties to the highest move"'))]
        assert len(keep) == 2 and "\n[" not in tail, "the test expects [robustness] last, with both perturbations"
        text = head + "\n[robustness]\n" + "\n".join(keep) + "\n"
    d = tmp_path / "shipped"
    d.mkdir(exist_ok=True)
    (d / f"{name}.toml").write_text(text)
    return d / f"{name}.toml"


def _sweep_rows(cli, exp, out, engine):
    import csv

    r = cli.run("sweep", str(exp), "--out", str(out), "--jobs", "2", "--seeds", "1", "--set", "duration=12",
                "--engine", engine, timeout=900)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(out / exp.stem / "results.csv")))
    assert rows and {x["engine"] for x in rows} == {engine} and all(x["kind"] == "igd" for x in rows)
    assert all(x["status"] == "finished" and len(x["digest"]) == 64 for x in rows), [x["reason"] for x in rows]
    return rows


def _check_report(sd, name):
    """The sweep's report: the detection table and figures, the seed's role, and for Table 7.1
    (the seed drives only the appearance time) the exact forms, robustness and paired tests."""
    import csv

    rep = (sd / "report.md").read_text()
    assert "| detection rate |" in rep and "Wilson" in rep and (sd / "detection_rate.png").stat().st_size > 0
    assert "![detection_rate](detection_rate.png)" in rep and "## What the seed varies" in rep
    assert "![modes](modes.png)" in rep and (sd / "modes.png").stat().st_size > 0  # the IGD arms' modes
    assert "epochs ending with two robots on one cell" in rep
    if name == "igd_table71":
        assert "**intruder appearance time**" in rep and "## Exact expectation over the appearance time" in rep
        assert "## Robustness of the headline" in rep and "epoch +1 tick" in rep
        assert "## Comparisons" in rep and "(mcnemar)" in rep
        rob = list(csv.DictReader(open(sd / "robustness.csv")))
        assert len(rob) == 8 * 2 and all(0.0 <= float(x["value"]) <= 1.0 + 1e-9 for x in rob)
        # the sweep (--jobs 2) computed the exact expectations two at a time in other processes:
        # each equals the same computation made here, in this process (two of them, one perturbed)
        from launch_scripts.sweep import analysis as A

        data = A.SweepData.read(sd)
        sets = next(iter(data.ex.robustness.values()))
        for _pj, cfg, cache in [A._exact_cases(data, None)[0], A._exact_cases(data, sets)[-1]]:
            assert json.loads(cache.read_text()) == json.loads(json.dumps(A._exact_one("igd", cfg, str(sd / "cfg"))))


def _two_points(name, tmp_path):
    """experiments/<name>.toml without [robustness], its grid cut to IGD at k = 1 against both
    intruder kinds (Table 7.1's two points that differ most: the crosser and the hider)."""
    exp = _without_robustness(name, tmp_path)
    text = exp.read_text()
    for old, new in (('"robots.policy" = ["igd", "sweep"]', '"robots.policy" = ["igd"]'),
                     ('"corridor.k" = [0, 1]', '"corridor.k" = [1]')):
        assert old in text, old
        text = text.replace(old, new)
    text = re.sub(r"(?ms)^\[\[compare\]\]\n.*?(?=^\[|\Z)", "", text)
    exp = tmp_path / "two_points" / f"{name}.toml"
    exp.parent.mkdir()
    exp.write_text(text)
    return exp


def _same_rows_and_compare(cli, tmp_path, procs, fast, a, b):
    """The processes' rows equal the engine's, and ``picket compare`` says so (and flags a changed
    digest)."""
    def strip(rs):
        return [{k: v for k, v in x.items() if k not in ("engine", "identity")} for x in rs]

    assert strip(procs) == strip(fast)
    r = cli.run("compare", str(a), str(b), timeout=60)
    n = len(procs)
    assert r.returncode == 0 and f"{n} runs in both; {n} identical" in r.stdout, r.stdout
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "results.csv").write_text((b / "results.csv").read_text().replace(fast[0]["digest"], "0" * 64, 1))
    r = cli.run("compare", str(a), str(bad), timeout=60)
    assert r.returncode == 1 and r.stdout.startswith(fast[0]["run_id"] + ": digest"), r.stdout


@pytest.mark.parametrize("name", [n if n in ("igd_table71", "igd_dropout", "igd_jam") else
                                  pytest.param(n, marks=pytest.mark.slow) for n in IGD_EXPERIMENTS])
def test_igd_experiment_runs_in_process_and_reports(cli, tmp_path, name):
    """Every IGD experiment file as shipped, but for two of its robustness perturbations, at its
    first seed (12-s missions) in the engine: every row finished, and its report checked."""
    _sweep_rows(cli, _two_perturbations(name, tmp_path), tmp_path / "inprocess", "inprocess")
    _check_report(tmp_path / "inprocess" / name, name)


@pytest.mark.processes
def test_igd_table71_as_processes_gives_the_engines_rows_on_two_points(cli, tmp_path):
    """docs/igd.md's claim in the default tier: two points of Table 7.1 (IGD, k = 1, the crosser
    and the hider) at the first seed as real processes give the in-process engine's rows,
    trajectory digests included. The full tier checks every point of every IGD file."""
    exp = _two_points("igd_table71", tmp_path)
    procs = _sweep_rows(cli, exp, tmp_path / "processes", "processes")
    fast = _sweep_rows(cli, exp, tmp_path / "inprocess", "inprocess")
    assert len(procs) == 2
    _same_rows_and_compare(cli, tmp_path, procs, fast, tmp_path / "processes" / "igd_table71",
                           tmp_path / "inprocess" / "igd_table71")


@pytest.mark.slow
@pytest.mark.processes
@pytest.mark.timeout(420)
@pytest.mark.parametrize("name", IGD_EXPERIMENTS)
def test_igd_experiment_gives_the_same_rows_as_processes_and_in_process(cli, tmp_path, name):
    """docs/igd.md's claim, for every IGD experiment file: every point of its grid at its first seed
    (12-s missions) run as real processes gives the same row as the in-process engine, trajectory
    digest included (rows, then ``picket compare``, which also flags a changed digest). The
    in-process sweep runs the file as shipped but for two of its robustness perturbations, and its
    report is checked."""
    exp = _without_robustness(name, tmp_path)
    assert "[robustness]" not in exp.read_text() and "[grid]" in exp.read_text()
    procs = _sweep_rows(cli, exp, tmp_path / "processes", "processes")
    fast = _sweep_rows(cli, _two_perturbations(name, tmp_path), tmp_path / "inprocess", "inprocess")
    _check_report(tmp_path / "inprocess" / name, name)
    _same_rows_and_compare(cli, tmp_path, procs, fast, tmp_path / "processes" / name, tmp_path / "inprocess" / name)


def test_outsiders_rule_is_a_checked_robots_key():
    """``robots.outsiders``: "yield" by default; an unknown rule is rejected, naming the key."""
    from picket.config import ConfigError

    assert igd().robots.outsiders == "yield"
    assert igd(robots={"outsiders": "ignore"}).robots.outsiders == "ignore"
    with pytest.raises(ConfigError, match=r"robots\.outsiders: must be one of"):
        igd(robots={"outsiders": "nearest"})
