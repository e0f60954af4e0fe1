"""Three hosts from one launch file, in Linux network namespaces, under mTLS and the ACL.

SLOW (a whole episode, three routers, TLS) and needs root: CI runs as root. It makes its own
private network — a switch namespace holding a bridge and one namespace per host, joined by
veth pairs, addresses in 10.213.77.0/24 that exist only inside them — so nothing touches the
machine's own interfaces. Each host runs ``boxpush launch FILE --host NAME`` inside its namespace,
exactly as on a separate machine (deploy/README.md has the same commands): ``arena`` runs the
world, vision and the recorder; ``team`` the robots; ``brain`` the learner. Once the team has
begun its second round (the status line of ``arena`` says so), the team host's link is cut for a
few seconds — longer than the routers' lease, so the link really dies — and restored; the box must
still arrive, and the log must show the gap. Namespaces are removed in ``finally`` even when the
test fails; without the rights to make them the test skips, saying why.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import pytest
from mcap.reader import make_reader

from agents.system.launch_file import SHIPPED_SCENARIOS
from tests.e2e.deploy_support import launch_toml, make_certs, write_users
from tests.support import CHILD_ENV, ROOT, kill_group

SUBNET = "10.213.77"
HOSTS = {"arena": ["world", "vision", "recorder"], "team": ["robot-1", "robot-2", "robot-3"],
         "brain": ["learner"]}
#: The routers' lease (ms) and how long the team's link stays down: longer, so it expires.
LEASE_MS, CUT_S = 2000, 5.0
#: Sim seconds the episode may take (the paper's scenario allows 300).
TIME_LIMIT_S = 1200.0
#: The whole episode, three hosts, on a loaded 2-core machine.
EPISODE_TIMEOUT_S = 600.0


def ip(*args: str) -> None:
    """Run ``ip args…``; CalledProcessError with its stderr if it fails."""
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=30)


class Network:
    """A switch namespace with a bridge, and one namespace per host with an address on it."""

    def __init__(self, tag: str) -> None:
        self.tag = tag
        self.switch = f"bxp-{tag}-sw"
        self.made: list[str] = []

    def ns(self, host: str) -> str:
        """The namespace of ``host``."""
        return f"bxp-{self.tag}-{host}"

    def address(self, index: int) -> str:
        """The address of the ``index``-th host (from 1)."""
        return f"{SUBNET}.{index}"

    def port(self, host: str) -> str:
        """The switch's port of ``host`` (cut it to cut the host off)."""
        return f"p-{host}"

    def build(self, hosts: list[str]) -> None:
        """Make the switch and the hosts; record each namespace as soon as it exists."""
        ip("netns", "add", self.switch)
        self.made.append(self.switch)
        ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        ip("-n", self.switch, "link", "set", "br0", "up")
        for index, host in enumerate(hosts, start=1):
            ns = self.ns(host)
            ip("netns", "add", ns)
            self.made.append(ns)
            ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name",
               self.port(host), "netns", self.switch)
            ip("-n", self.switch, "link", "set", self.port(host), "master", "br0", "up")
            ip("-n", ns, "addr", "add", f"{self.address(index)}/24", "dev", "eth0")
            ip("-n", ns, "link", "set", "eth0", "up")
            ip("-n", ns, "link", "set", "lo", "up")  # a host reaches its own address over lo

    def set_link(self, host: str, up: bool) -> None:
        """Plug ``host`` in or out of the switch."""
        ip("-n", self.switch, "link", "set", self.port(host), "up" if up else "down")

    def remove(self) -> None:
        """Delete every namespace made (their veths go with them)."""
        for ns in reversed(self.made):
            with contextlib.suppress(subprocess.CalledProcessError):
                ip("netns", "del", ns)
        self.made.clear()


@pytest.fixture
def network() -> Iterator[Network]:
    """The private network, torn down whatever happens; a skip where it cannot be made."""
    if shutil.which("ip") is None:
        pytest.skip("iproute2's `ip` is not installed (.ci/run installs it)")
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (CI runs as root)")
    net = Network(str(os.getpid()))
    try:
        try:
            net.build(list(HOSTS))
        except subprocess.CalledProcessError as exc:
            if not net.made:
                pytest.skip(f"cannot make network namespaces here: {exc.stderr.strip()}")
            raise
        yield net
    finally:
        net.remove()


class Share:
    """One host's ``boxpush launch FILE --host NAME``, run inside the host's namespace."""

    def __init__(self, net: Network, host: str, file: Path, folder: Path) -> None:
        self.host = host
        self.stdout = folder / f"{host}.out"
        self.stderr = folder / f"{host}.err"
        self.rounds: list[int] = []
        #: Set at round 2, or when the share's stderr ends (it exited): no wait outlives it.
        self.second_round = threading.Event()
        cmd = ["ip", "netns", "exec", net.ns(host), sys.executable, "-m", "agents.cli",
               "launch", str(file), "--host", host, "--json"]
        # `ip netns exec` execs the command in place: the share's parent is this test, so it
        # dies with the test (the runtime's parent watch) if the test is killed.
        with self.stdout.open("wb") as out:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=CHILD_ENV, stdin=subprocess.DEVNULL,
                                         stdout=out, stderr=subprocess.PIPE,
                                         start_new_session=True)
        threading.Thread(target=self._read, args=(self.proc.stderr,), daemon=True).start()

    def _read(self, stream: IO[bytes] | None) -> None:
        assert stream is not None
        with self.stderr.open("ab") as log:
            for line in stream:
                log.write(line)
                log.flush()
                if found := re.search(rb"round=(\d+)", line):
                    self.rounds.append(int(found.group(1)))
                    if self.rounds[-1] >= 2:
                        self.second_round.set()
        self.second_round.set()

    def summary(self) -> dict[str, Any]:
        """The share's JSON summary (after it exited)."""
        text = self.stdout.read_text()
        assert text, f"host {self.host} printed no summary; stderr:\n{self.tail()}"
        result: dict[str, Any] = json.loads(text)
        return result

    def tail(self) -> str:
        """The end of the share's stderr (for assertion messages)."""
        return self.stderr.read_text(errors="replace")[-3000:] if self.stderr.exists() else ""


def write_launch(net: Network, folder: Path, out: Path) -> Path:
    """Certificates for each host's address, the logins, and the launch file."""
    addresses = {h: net.address(i) for i, h in enumerate(HOSTS, start=1)}
    make_certs(folder / "certs", *(f"{h}={a}" for h, a in addresses.items()))
    write_users(folder / "certs" / "users.txt")
    endpoint = {h: f"tls/{a}:7447" for h, a in addresses.items()}
    hosts = [(h, endpoint[h], [] if h == "arena" else [endpoint["arena"]], agents)
             for h, agents in HOSTS.items()]
    # The paper's scenario with more sim time: at ``--speed max`` on a loaded machine the world's
    # clock runs ahead of the robots, and the cut costs some more.
    paper = (SHIPPED_SCENARIOS / "paper.toml").read_text()
    scenario = folder / "paper-long.toml"
    scenario.write_text(re.sub(r"(?m)^time_limit = .*$", f"time_limit = {TIME_LIMIT_S}", paper))
    file = folder / "three-hosts.toml"
    file.write_text(launch_toml(f"netns-{net.tag}", hosts, out=out, secure=True,
                                extra=f"lease_ms = {LEASE_MS}", scenario=scenario.name))
    return file


def heartbeat_gap(path: Path, sender: str) -> float:
    """The longest wall-time gap (s) between two heartbeats of ``sender`` in the log."""
    times = []
    with path.open("rb") as f:
        for schema, _, message in make_reader(f).iter_messages(log_time_order=True):
            if (schema is not None and schema.name == "Heartbeat"
                    and json.loads(message.data)["header"]["sender"] == sender):
                times.append(message.log_time / 1e9)
    return max(b - a for a, b in itertools.pairwise(times))


def done_messages(path: Path) -> list[dict[str, Any]]:
    """Every ``Done`` in the log."""
    with path.open("rb") as f:
        return [json.loads(message.data) for schema, _, message in make_reader(f).iter_messages()
                if schema is not None and schema.name == "Done"]


@pytest.mark.timeout(EPISODE_TIMEOUT_S + 120)
def test_three_hosts_reach_the_goal_under_mtls_and_acl_through_a_cut_link(
        network: Network, tmp_path: Path) -> None:
    out = tmp_path / "three-hosts.mcap"
    file = write_launch(network, tmp_path, out)
    # Started in reverse: the team and the brain wait for the arena's router, and say so.
    shares = {h: Share(network, h, file, tmp_path) for h in reversed(HOSTS)}
    try:
        arena = shares["arena"]
        arena.second_round.wait(EPISODE_TIMEOUT_S)
        assert arena.rounds and arena.rounds[-1] >= 2, (
            f"the team never began round 2; arena:\n{arena.tail()}\nteam:\n"
            f"{shares['team'].tail()}")
        cut_at = arena.rounds[-1]
        network.set_link("team", up=False)
        try:
            time.sleep(CUT_S)  # the fault's duration, not synchronisation
        finally:
            network.set_link("team", up=True)
        deadline = time.monotonic() + EPISODE_TIMEOUT_S
        for host, share in shares.items():
            try:
                share.proc.wait(max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                # Which host hung, and what every host said last: what the next look needs.
                pytest.fail(f"host {host} had not ended {EPISODE_TIMEOUT_S:g} s after the cut\n"
                            + "\n".join(f"{h}:\n{s.tail()}" for h, s in shares.items()))
        codes = {h: s.proc.returncode for h, s in shares.items()}
        assert codes == dict.fromkeys(HOSTS, 0), (
            f"exit codes {codes}\n" + "\n".join(f"{h}:\n{s.tail()}" for h, s in shares.items()))
        summaries = {h: s.summary() for h, s in shares.items()}
        assert all(s["success"] for s in summaries.values()), summaries
        assert summaries["arena"]["rounds"] > cut_at  # rounds went on after the cut
        assert any(d.get("success") for d in done_messages(out))
        # The arena really lost the team for a while: the robots' heartbeats stopped.
        assert heartbeat_gap(out, "robot-1") >= LEASE_MS / 1000
    finally:
        for share in shares.values():
            if share.proc.poll() is None:
                kill_group(share.proc)
