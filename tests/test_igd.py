"""IGD in the runtime (issue #4, in progress): the world, the agents, the game modes under faults."""

import numpy as np

from conftest import SCENARIOS, load_summary, only_run_dir
from launch_scripts.engine import run_inprocess
from picket import scenario as S


def igd(**over):
    d = {"kind": "igd", "name": "t", "duration": 40.0, "intruders": [{"appear_min": 1e3, "appear_max": 1e3}]}
    for k, v in over.items():
        d[k] = v
    return S.resolve(S.parse(d))


def nodes_of(sc):
    """Run in-process and return the robot nodes too."""
    import launch_scripts.engine as E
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


def test_component_members_compute_identical_joint_actions():
    """Robots on cells 0, 1, 3 all hear each other (distances a, a, 2R): one component, and every
    member computes the same joint action at every epoch it is cooperative."""
    sc = igd(robots={"start": [0, 1, 3]}, duration=12.0)
    _, robots = nodes_of(sc)
    logs = [dict((t, (m, c)) for t, m, c in r.mode_log) for r in robots]
    assert logs[0][0] == ("coop", (1, 2, 3))
    # epochs where the three form one component and each has the others' data of that tick
    # (a clique); with a multi-hop component a member lacks fresh data of the far end (no relaying)
    together = [t for t in logs[0] if all(lg.get(t) == ("coop", (1, 2, 3)) for lg in logs)
                and all(t in r.joint_log for r in robots)]
    assert len(together) >= 2
    for t in together:  # at every such epoch the three computed the same joint action
        assert robots[0].joint_log[t] == robots[1].joint_log[t] == robots[2].joint_log[t], t


def test_partition_each_side_plays_on_its_own():
    sc = igd(robots={"start": [0, 1, 3]}, faults=[{"kind": "partition", "groups": [["r1"], ["r2", "r3"]]}],
             duration=12.0)
    _, robots = nodes_of(sc)
    for t, mode, comp in robots[0].mode_log[1:]:
        assert comp == (1,) and mode in ("noncoop", "absent")
    for r in robots[1:]:
        assert all(1 not in comp for _, _, comp in r.mode_log[1:])


def test_total_loss_switches_to_noncoop_within_link_timeout_and_back():
    sc = igd(robots={"start": [0, 1, 3]}, faults=[{"kind": "drop", "p": 1.0, "start": 10.0, "end": 24.0}],
             duration=40.0)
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


def test_detection_is_continuous_between_ticks():
    from world.igd_sim import IgdWorldCore

    sc = igd(robots={"start": [4, 0, 8]}, intruders=[{"kind": "hider", "v": 12.0, "appear_min": 0.0, "appear_max": 0.0}],
             dt=0.5)
    core = IgdWorldCore(sc)
    c = core.c
    mid = c.centre(4)
    # a fast intruder crossing near robot 1 inside one step: from 3 m left to 3 m right, 0.5 R off
    core.intr[0].status, core.intr[0].xy, core.intr[0].appeared = "active", mid + [-3.0, 0.5], 0.0
    ev = core.step(np.zeros((3, 2)), np.array([[12.0, 0.0]]))
    assert [e["type"] for e in ev] == ["detection"] and ev[0]["robot"] == 1
    assert 0.0 < ev[0]["time"] < sc.dt


def test_igd_multiprocess_matches_the_engine_and_records(cli, tmp_path):
    path = SCENARIOS / "igd_k0.toml"
    out = tmp_path / "runs"
    r = cli.run("run", str(path), "--out", str(out), timeout=180)
    assert r.returncode == 0, r.stderr
    run_dir = only_run_dir(out)
    s = load_summary(run_dir)
    ref = run_inprocess(S.resolve(S.read(path)))
    assert s["trajectory_digest"] == ref["digest"]
    assert s["igd"]["intruders"][0]["status"] == ref["intruders"][0]["status"]
    from comms import telemetry

    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    ents = telemetry.read_entities(run_dir / "recording.rrd")
    for e in ("/world/cells", "/world/robots", "/agents/r1/mode", "/agents/r1/payoff", "/world/sensing"):
        assert ents.get(e, 0) > 0, e
