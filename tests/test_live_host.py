"""The live page (and every Meshcat this package starts) listens on the loopback interface unless
asked otherwise: the bound address of its port is read from the kernel's socket table
(/proc/net/tcp, /proc/net/tcp6); no traffic is sent anywhere."""

from __future__ import annotations

import gc
import ipaddress
import socket
import struct
import warnings
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

from hsmm_drake.live.session import LiveSession, check_host, is_loopback
from hsmm_drake.recording import quiet_meshcat
from hsmm_drake.skill import Skill

pytestmark = pytest.mark.skipif(not Path("/proc/net/tcp").is_file(), reason="needs Linux's /proc/net/tcp")

LISTEN = "0A"


def _address(hex_address: str):
    """An address of /proc/net/tcp{,6}: 32-bit words of network-order bytes, each printed as a
    host-order integer (``0100007F`` is 127.0.0.1 on a little-endian machine)."""
    words = [int(hex_address[i:i + 8], 16) for i in range(0, len(hex_address), 8)]
    return ipaddress.ip_address(b"".join(struct.pack("=I", w) for w in words))


def _own_socket_inodes() -> set[str]:
    """The inodes of this process's sockets (other processes may listen on the same port elsewhere)."""
    inodes = set()
    for fd in Path("/proc/self/fd").iterdir():
        try:
            target = str(fd.readlink())
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    return inodes


def listening_addresses(port: int) -> set[str]:
    """The local addresses on which a TCP socket of this process listens on ``port`` (IPv4, IPv6)."""
    own = _own_socket_inodes()
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        path = Path(table)
        if not path.is_file():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            local, state = fields[1], fields[3]
            address, _, port_hex = local.partition(":")
            if state == LISTEN and int(port_hex, 16) == port and fields[9] in own:
                found.add(str(_address(address)))
    return found


def _port(url: str) -> int:
    return urlparse(url).port


@pytest.fixture(scope="module")
def planar_skill():
    t = np.linspace(0.0, 1.0, 60)[:, None]
    rng = np.random.default_rng(0)
    demos = [np.hstack([30 * np.cos(np.pi * t), 30 * np.sin(np.pi * t)]) + rng.normal(scale=0.5, size=2)
             for _ in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Skill.fit(demos, 0.02, 3, stability="via_points", order=1)


def _listening_of_session(skill, **kwargs) -> set[str]:
    session = LiveSession("s-shape", skill, realtime_rate=1.0, **kwargs)
    session.start()
    try:
        port = _port(session.wait_ready(timeout=60))
        return listening_addresses(port)
    finally:
        session.request_stop()
        session.join(timeout=30)
        del session
        gc.collect()


def test_the_socket_table_reader_sees_a_socket_of_this_test():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.3", 0))
        s.listen()
        assert listening_addresses(s.getsockname()[1]) == {"127.0.0.3"}


def test_the_live_page_listens_on_loopback_only_by_default(planar_skill):
    addresses = _listening_of_session(planar_skill)
    assert addresses and all(ipaddress.ip_address(a).is_loopback for a in addresses), addresses


def test_the_live_page_listens_where_host_says(planar_skill):
    # another loopback address: it proves the host reaches Meshcat without exposing anything (an
    # earlier test's Meshcat of this process may still hold the same port on 127.0.0.1)
    addresses = _listening_of_session(planar_skill, host="127.0.0.2")
    assert "127.0.0.2" in addresses and all(ipaddress.ip_address(a).is_loopback for a in addresses), addresses


def test_recording_meshcats_listen_on_loopback_only():
    meshcat = quiet_meshcat()
    addresses = listening_addresses(meshcat.port())
    assert addresses and all(ipaddress.ip_address(a).is_loopback for a in addresses), addresses
    del meshcat
    gc.collect()


def test_hosts_are_checked_and_classified():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("*") and not is_loopback("192.168.1.5")
    for bad in ("", "a b", "http://x", 7000, None):
        with pytest.raises(ValueError, match="host"):
            check_host(bad)
