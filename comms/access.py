"""Who may join a run's Zenoh router, and what each node may do there.

The run's router (the launcher's session) admits only the run's processes: Zenoh ``usrpwd``
authentication with one user per node (``world``, ``r<i>``, ``x<j>``, ``operator``), each password
derived from the run's key (:func:`password`), so a child that has the key has its password and
nothing else is handed out. Zenoh's access control (default deny) then lets each user

- publish (``put``) only on the keys it owns (:func:`comms.keys.owner`),
- declare a liveliness token only on its own ``alive/<node>``,
- subscribe only to what its role reads (a robot: its own observation, ``ctl``, ``nbr/**``; an
  intruder: its observation and ``ctl``; the operator: ``fault_ack``; the world: the run),
- watch liveliness and receive what it subscribed to.

A client without credentials, or with wrong ones, is refused at connect (``zenoh.open`` raises).
Pure functions: the ACL is data, the config keys are set in comms/session.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from comms import keys
from comms.kdf import hkdf_sha256
from picket import nodes
from picket.runinfo import RunInfo, read_key

#: HKDF salt of the Zenoh passwords (distinct from the MAVLink key secrets').
_PW_SALT = b"picket/zenoh-usrpwd/v1"


def password(run_key: bytes, node: str) -> str:
    """Node ``node``'s Zenoh password: 48 hex digits, HKDF-SHA256 of the run key with its name."""
    return hkdf_sha256(run_key, _PW_SALT, node.encode(), 24).hex()


def dictionary(run_key: bytes, node_names: list[str]) -> str:
    """The router's usrpwd dictionary: one ``user:password`` line per node."""
    return "".join(f"{n}:{password(run_key, n)}\n" for n in node_names)


def credentials(info: RunInfo, run_dir: Path, node: str) -> dict[str, str]:
    """``node``'s Zenoh credentials (``user``, ``password``) for the run ``info`` describes (its
    runtime.json) when the run's router authenticates, else none: keyword arguments of
    comms.session.open_session."""
    if not info.auth:
        return {}
    return {"user": node, "password": password(read_key(run_dir), node)}


def _rule(rid: str, messages: list[str], flow: str, exprs: list[str]) -> dict[str, Any]:
    return {"id": rid, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": exprs}


def _reads(run: str, node: str) -> list[str]:
    """The key expressions node ``node`` may subscribe to."""
    root = keys.root(run)
    if node == "world":
        return [f"{root}/**"]
    if node == "operator":
        return [keys.fault_ack(run)]
    own = [keys.obs(run, node), keys.ctl(run)]
    return own + [f"{root}/nbr/**"] if nodes.is_robot(node) else own


def _writes(run: str, node: str) -> list[str]:
    """The key expressions node ``node`` may publish on: exactly the keys it owns."""
    if node == "world":
        return [f"{keys.root(run)}/obs/*", keys.ctl(run), keys.fault_ack(run)]
    if node == "operator":
        return [keys.fault(run)]
    out = [keys.cmd(run, node)]
    if nodes.is_robot(node):
        out.append(keys.nbr_idx(run, nodes.index_of(node)))
    return out


def acl(run: str, node_names: list[str]) -> dict[str, Any]:
    """The router's ``access_control`` section for a run with these nodes (default deny)."""
    root = keys.root(run)
    rules = [_rule("egress", ["put", "delete", "liveliness_token", "reply", "declare_subscriber",
                               "declare_liveliness_subscriber"], "egress", [f"{root}/**"]),
             _rule("watch", ["declare_liveliness_subscriber", "liveliness_query"], "ingress",
                   [keys.alive_all(run)])]
    subjects, policies = [], []
    for n in node_names:
        rules += [_rule(f"put_{n}", ["put", "delete"], "ingress", _writes(run, n)),
                  _rule(f"token_{n}", ["liveliness_token"], "ingress", [keys.alive(run, n)]),
                  _rule(f"sub_{n}", ["declare_subscriber"], "ingress", _reads(run, n))]
        subjects.append({"id": f"u_{n}", "usernames": [n]})
        policies.append({"id": f"p_{n}", "subjects": [f"u_{n}"],
                         "rules": ["egress", "watch", f"put_{n}", f"token_{n}", f"sub_{n}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}
