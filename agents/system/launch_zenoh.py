"""Zenoh's own configs for one host of a launch file: its router's, and every session's on it.

Nothing here is a transport of ours: these are zenoh JSON5 configs (written as JSON, which JSON5
reads) with zenoh's keys — ``transport.link.tls`` for mTLS, ``transport.auth.usrpwd`` for logins,
``access_control`` for the ACL. The ACL gives every login exactly what it needs: all of them may
subscribe (data and liveliness) under the run's prefix and receive everything; each may publish
only its own keys — a robot its ``robot/<id>/…`` set-points and the team's keys, the world its
``world/…`` topics and the robots' ``Sense``, vision ``vision/…``, the learner its ``Advice`` —
plus its own heartbeat and liveliness token; ``supervisor`` and ``viewer`` publish nothing. The
routers (login ``router``) pass everything of the run between them. Scouting stays off: a
session reaches only the endpoints named here.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.system.launch_file import HostEntry, LaunchFile

__all__ = ["HostConfigs", "access_control", "publish_keys", "router_config", "session_config",
           "write_host_configs"]

#: The router login; the supervisor's (it only listens); a read-only viewer's (Foxglove, replay).
ROUTER_USER, SUPERVISOR_USER, VIEWER_USER = "router", "supervisor", "viewer"
_READ_INGRESS = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query",
                 "query"]
_EVERYTHING = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
               "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def publish_keys(run: str, user: str) -> list[str]:
    """The keys ``user`` may publish on in ``run`` (relative topics as in ``protocol.topics``)."""
    if user in (SUPERVISOR_USER, VIEWER_USER):
        return []
    # Every agent announces its parameters (the log's record of how it ran, for replay).
    own = [f"heartbeat/{user}", f"params/{user}"]
    if user == "world":
        own += ["world/**", "robot/*/sense"]
    elif user == "vision":
        own += ["vision/**"]
    elif user == "learner":
        own += ["learner/advice", "learner/knowledge"]
    elif user.startswith("robot-"):
        own += [f"robot/{user}/drive", f"robot/{user}/push", "team/**", "learner/request",
                "learner/experience"]
    return [f"boxpush/{run}/{key}" for key in own]


def router_id(run: str, host: str) -> str:
    """The zenoh id of ``host``'s router in ``run`` (fixed, so the other routers' ACL can name
    it; 32 hex digits, the first never 0: zenoh refuses ids with a leading zero)."""
    return "b" + hashlib.sha256(f"boxpush/{run}/router/{host}".encode()).hexdigest()[:31]


def access_control(run: str, agents: list[str], hosts: list[str],
                   tls: bool = False) -> dict[str, Any]:
    """zenoh's ``access_control`` section for a run with these agents and hosts (deny by
    default)."""
    prefix = f"boxpush/{run}/**"
    rules: list[dict[str, Any]] = [
        {"id": "read", "messages": _READ_INGRESS, "flows": ["ingress"], "permission": "allow",
         "key_exprs": [prefix]},
        {"id": "deliver", "messages": _EVERYTHING, "flows": ["egress"], "permission": "allow",
         "key_exprs": [prefix]},
        {"id": "route", "messages": _EVERYTHING, "flows": ["ingress", "egress"],
         "permission": "allow", "key_exprs": [prefix]},
    ]
    subjects: list[dict[str, Any]] = [
        {"id": "readers", "usernames": [*agents, SUPERVISOR_USER, VIEWER_USER]},
        # A router that dialled in logged in as ``router``; a router this one dialled did not
        # log in to it (logins go one way), so it is known by its zenoh id — and, with TLS, by
        # its certificate as well.
        {"id": "routers", "usernames": [ROUTER_USER]},
        {"id": "dialled-routers", "zids": [router_id(run, h) for h in hosts],
         **({"cert_common_names": hosts} if tls else {})},
    ]
    policies: list[dict[str, Any]] = [
        {"id": "readers", "rules": ["read", "deliver"], "subjects": ["readers"]},
        {"id": "routers", "rules": ["route"], "subjects": ["routers", "dialled-routers"]},
    ]
    for agent in agents:
        rules.append({"id": f"publish-{agent}", "messages": ["put", "delete"],
                      "flows": ["ingress"], "permission": "allow",
                      "key_exprs": publish_keys(run, agent)})
        rules.append({"id": f"token-{agent}", "messages": ["liveliness_token"],
                      "flows": ["ingress"], "permission": "allow",
                      "key_exprs": [f"boxpush/{run}/alive/{agent}"]})
        subjects.append({"id": f"as-{agent}", "usernames": [agent]})
        policies.append({"id": f"as-{agent}", "rules": [f"publish-{agent}", f"token-{agent}"],
                         "subjects": [f"as-{agent}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def read_users(path: Path) -> dict[str, str]:
    """A zenoh ``user:password`` dictionary file as a mapping."""
    users: dict[str, str] = {}
    for line in path.read_text().splitlines():
        user, sep, password = line.partition(":")
        if sep:
            users[user] = password
    return users


def _tls(launch: LaunchFile, host: HostEntry, *, listen: bool) -> dict[str, Any]:
    # Both ends must enable mTLS: the router to ask for a client certificate, the client to
    # present one. Every session on a host presents the host's certificate.
    tls: dict[str, Any] = {
        "root_ca_certificate": str(launch.cert("ca.pem")), "enable_mtls": True,
        "connect_certificate": str(launch.cert(f"{host.name}.pem")),
        "connect_private_key": str(launch.cert(f"{host.name}.key")),
        "verify_name_on_connect": True,
    }
    if listen:
        tls |= {"listen_certificate": str(launch.cert(f"{host.name}.pem")),
                "listen_private_key": str(launch.cert(f"{host.name}.key"))}
    return tls


def _common(launch: LaunchFile, host: HostEntry, user: str, *, router: bool) -> dict[str, Any]:
    cfg: dict[str, Any] = {"scouting": {"multicast": {"enabled": False}}, "transport": {}}
    if launch.lease_ms is not None:
        cfg["transport"]["link"] = {"tx": {"lease": launch.lease_ms}}
    if launch.security.tls:
        cfg["transport"].setdefault("link", {})["tls"] = _tls(launch, host, listen=router)
    if launch.security.acl:
        assert launch.security.users is not None
        users_file = launch.path(launch.security.users)
        auth: dict[str, Any] = {"user": user, "password": read_users(users_file)[user]}
        if router:
            auth["dictionary_file"] = str(users_file)
        cfg["transport"]["auth"] = {"usrpwd": auth}
    return cfg


def router_config(launch: LaunchFile, host: HostEntry) -> dict[str, Any]:
    """The config of ``host``'s router: listen, reach the other routers (retrying, with
    backoff, in the background), TLS, logins and the ACL as the launch file says."""
    cfg = _common(launch, host, ROUTER_USER, router=True)
    cfg |= {
        "id": router_id(launch.run, host.name),
        "mode": "router",
        "listen": {"endpoints": [host.listen]},
        # A router opens at once and keeps dialling unreachable peers in the background
        # (zenoh's default for routers); the retry period starts short and doubles.
        "connect": {"endpoints": list(host.connect),
                    "retry": {"period_init_ms": 250, "period_max_ms": 4000,
                              "period_increase_factor": 2}},
    }
    if launch.security.acl:
        agents = [a for h in launch.hosts for a in h.agents]
        cfg["access_control"] = access_control(launch.run, agents, [h.name for h in launch.hosts],
                                               tls=launch.security.tls)
    return cfg


def session_config(launch: LaunchFile, host: HostEntry, user: str) -> dict[str, Any]:
    """The config of a client session on ``host`` logging in as ``user`` (mode and endpoints
    are set by the process from its arguments)."""
    return _common(launch, host, user, router=False)


@dataclass(frozen=True)
class HostConfigs:
    """The config files written for one host: its router's and each login's."""

    router: Path
    sessions: dict[str, Path]

    def session(self, user: str) -> Path | None:
        """The file of ``user``'s sessions, or None when the launch needs none (no security)."""
        return self.sessions.get(user)


def write_host_configs(launch: LaunchFile, host: HostEntry, folder: Path) -> HostConfigs:
    """Write ``host``'s router config and (with security on) one per login into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    router = folder / f"router-{host.name}.json5"
    _write(router, router_config(launch, host))
    sessions: dict[str, Path] = {}
    if launch.security.tls or launch.security.acl:
        for user in (*host.agents, SUPERVISOR_USER):
            sessions[user] = folder / f"session-{user}.json5"
            _write(sessions[user], session_config(launch, host, user))
    return HostConfigs(router, sessions)


def _write(path: Path, config: dict[str, Any]) -> None:
    # The files may hold passwords: readable by their owner only.
    path.touch(mode=0o600, exist_ok=True)
    path.write_text(json.dumps(config, indent=2) + "\n")
