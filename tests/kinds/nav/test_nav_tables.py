"""picket nav-tables: the clearance claim of a thesis set-up, at dt and at a finer dt."""

from launch_scripts.studies import nav_tables


def test_claim_row_pesa_one_at_two_dts():
    rows = [nav_tables.claim_row(*nav_tables._run("pesa_one.toml", dt_factor=f)) for f in (1, 2)]
    assert rows[1]["dt"] == rows[0]["dt"] / 2
    for c in rows:
        assert c["bound"] == 0.95                      # ε − μ0 = 1 − 5 % of 1 (scenarios/pesa_one.toml)
        assert c["steps"] >= 6 and c["collisions"] == 0
        assert c["holds"] == (c["low"] >= c["bound"] - 1e-9)
    assert abs(rows[0]["low"] - rows[1]["low"]) < 0.05  # the per-step clearance is not a dt artefact


def test_dt_table_lists_every_setup_at_every_factor(monkeypatch):
    calls = []
    monkeypatch.setattr(nav_tables, "_run",
                        lambda name, dt_factor=1, **kw: calls.append((name, dt_factor)) or (None, None))
    monkeypatch.setattr(nav_tables, "claim_row", lambda sc, r: {"dt": 0.05, "steps": 3, "low": 0.5, "bound": 0.45,
                                                               "collisions": 0, "holds": True})
    lines = nav_tables.dt_table((5, 25))
    n = len(nav_tables.SETUPS)
    assert [f for _, f in calls] == [1, 5, 25] * n
    assert sum(1 for ln in lines if ln.startswith("| Table")) == 3 * n
