"""Launch files: a good one loads and plans; a bad one fails before anything starts, naming the
file, the key and the reason."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from agents.system.launch_file import LaunchError
from agents.system.launch_plan import plan_host
from agents.system.launch_zenoh import router_id
from tests.e2e.deploy_support import launch_toml, load, make_certs, write_users
from tests.support import ROOT

ALL = ["world", "vision", "learner", "recorder", "robot-1", "robot-2", "robot-3"]
A, B = "tcp/127.0.0.1:7471", "tcp/127.0.0.1:7472"


def two_hosts(first: list[str], second: list[str]) -> list[tuple[str, str, list[str], list[str]]]:
    return [("arena", A, [], first), ("team", B, [A], second)]


def fails(tmp_path: Path, text: str) -> LaunchError:
    with pytest.raises(LaunchError) as info:
        load(tmp_path / "bad.toml", text)
    assert str(tmp_path / "bad.toml") in str(info.value)
    return info.value


def test_a_good_file_plans_each_host_with_the_others_as_remote(tmp_path: Path) -> None:
    hosts = two_hosts(ALL[:4], ALL[4:])
    launch = load(tmp_path / "ok.toml", launch_toml("ok", hosts, out=tmp_path / "ok.mcap",
                                                    secure=False))
    plan = plan_host(launch, "team", log_dir=tmp_path / "logs")
    assert plan.spec.endpoint == B and plan.spec.router_connect == (A,)
    assert {a.id: a.host for a in plan.spec.agents} == {
        **dict.fromkeys(ALL[:4], "arena"), **dict.fromkeys(ALL[4:], "team")}
    assert [(r.name, r.endpoint) for r in plan.remote] == [("arena", A)]
    assert plan.session_config is None  # no security: plain sessions


def test_a_host_named_twice_is_refused(tmp_path: Path) -> None:
    hosts = [("arena", A, [], ALL[:4]), ("arena", B, [A], ALL[4:])]
    error = fails(tmp_path, launch_toml("x", hosts, out=tmp_path / "x.mcap", secure=False))
    assert error.key == "hosts[1].name" and "named twice" in error.reason


def test_an_agent_nobody_runs_is_refused(tmp_path: Path) -> None:
    error = fails(tmp_path, launch_toml("x", two_hosts(ALL[:3], ALL[4:]),
                                        out=tmp_path / "x.mcap", secure=False))
    assert error.key == "hosts" and "recorder" in error.reason


def test_an_agent_on_two_hosts_is_refused(tmp_path: Path) -> None:
    error = fails(tmp_path, launch_toml("x", two_hosts(ALL[:5], ALL[4:]),
                                        out=tmp_path / "x.mcap", secure=False))
    assert error.key == "hosts[1].agents[0]" and "robot-1" in error.reason


def test_an_unknown_agent_and_an_unknown_key_are_refused(tmp_path: Path) -> None:
    hosts = two_hosts([*ALL[:4], "robot-4"], ALL[4:])
    error = fails(tmp_path, launch_toml("x", hosts, out=tmp_path / "x.mcap", secure=False))
    assert error.key == "hosts[0].agents[4]" and "unknown agent" in error.reason
    error = fails(tmp_path, launch_toml("x", two_hosts(ALL[:4], ALL[4:]),
                                        out=tmp_path / "x.mcap", secure=False, extra="colour = 1"))
    assert error.key == "colour" and error.reason == "unknown key"


def test_a_connect_to_no_host_is_refused(tmp_path: Path) -> None:
    hosts = [("arena", A, [], ALL[:4]), ("team", B, ["tcp/127.0.0.1:9"], ALL[4:])]
    error = fails(tmp_path, launch_toml("x", hosts, out=tmp_path / "x.mcap", secure=False))
    assert error.key == "hosts[1].connect[0]"


def secure_hosts() -> list[tuple[str, str, list[str], list[str]]]:
    a, b = A.replace("tcp/", "tls/"), B.replace("tcp/", "tls/")
    return [("arena", a, [], ALL[:4]), ("team", b, [a], ALL[4:])]


def test_a_missing_certificate_is_refused(tmp_path: Path) -> None:
    make_certs(tmp_path / "certs", "arena")  # no certificate for host "team"
    write_users(tmp_path / "certs" / "users.txt")
    error = fails(tmp_path, launch_toml("x", secure_hosts(), out=tmp_path / "x.mcap",
                                        secure=True))
    assert error.key == "security.certs" and "team.pem" in error.reason


def test_plain_endpoints_under_tls_and_missing_logins_are_refused(tmp_path: Path) -> None:
    make_certs(tmp_path / "certs", "arena", "team")
    write_users(tmp_path / "certs" / "users.txt", {"router": "x", "supervisor": "y"})
    error = fails(tmp_path, launch_toml("x", secure_hosts(), out=tmp_path / "x.mcap",
                                        secure=True))
    assert error.key == "security.users" and "robot-1" in error.reason
    error = fails(tmp_path, launch_toml("x", two_hosts(ALL[:4], ALL[4:]),
                                        out=tmp_path / "x.mcap", secure=True))
    assert error.key == "hosts[0].listen" and "tls/" in error.reason


def test_the_shipped_launch_files_load(tmp_path: Path) -> None:
    load(tmp_path / "local.toml", (ROOT / "deploy" / "local.toml").read_text())
    shutil.copy(ROOT / "deploy" / "three-hosts.toml", tmp_path)
    make_certs(tmp_path / "certs", "arena", "team", "brain")
    write_users(tmp_path / "certs" / "users.txt")
    launch = load(tmp_path / "three-hosts.toml", (tmp_path / "three-hosts.toml").read_text())
    assert [h.name for h in launch.hosts] == ["arena", "team", "brain"]


def test_boxpush_launch_exits_2_on_a_bad_file_naming_the_problem(tmp_path: Path) -> None:
    hosts = [("arena", A, [], ALL[:4]), ("arena", B, [A], ALL[4:])]
    bad = tmp_path / "bad.toml"
    bad.write_text(launch_toml("x", hosts, out=tmp_path / "x.mcap", secure=False))
    proc = subprocess.run([sys.executable, "-m", "agents.cli", "launch", str(bad)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert f"{bad}: hosts[1].name: host 'arena' is named twice" in proc.stderr
    assert not (tmp_path / "x.logs").exists()  # nothing was planned, let alone started


def test_router_ids_are_ids_zenoh_accepts() -> None:
    # A hash may start with 0, which zenoh refuses as an id: every run's ids must be accepted.
    ids = {router_id(f"run-{i}", host) for i in range(64) for host in ("arena", "team")}
    assert len(ids) == 128
    for zid in ids:
        zenoh.Config().insert_json5("id", json.dumps(zid))


@pytest.mark.parametrize("agent", ALL)
def test_the_access_list_lets_every_agent_say_what_the_runtime_has_it_say(agent: str) -> None:
    from agents.system.launch_zenoh import publish_keys
    from protocol.topics import AGENT_PARAMS, HEARTBEAT, KNOWLEDGE

    allowed = [zenoh.KeyExpr(k) for k in publish_keys("r", agent)]
    said = [HEARTBEAT.key("r", agent), AGENT_PARAMS.key("r", agent)]
    if agent == "learner":
        said.append(KNOWLEDGE.key("r"))  # its knowledge snapshots, attached to the log
    for key in said:
        assert any(a.includes(zenoh.KeyExpr(key)) for a in allowed), key
    # and only its own: not another agent's parameters
    assert not any(a.includes(zenoh.KeyExpr(AGENT_PARAMS.key("r", "someone-else")))
                   for a in allowed)
