"""The backends of a reproduction: the local loop, and the checks done before Ray connects
(the Ray backend itself runs in test_reproduce.py, beside the local results it must equal)."""

from __future__ import annotations

import socket

import pytest

from hybridhrl.report import backend


def test_the_local_backend_runs_each_job_in_order_and_tells_of_it():
    done, told = [], []
    backend.local([("a", "dir_a"), ("b", "dir_b")], lambda run, folder: done.append(folder),
                  told.append)
    assert done == ["dir_a", "dir_b"] and told == ["a", "b"]


@pytest.mark.parametrize("address, host, port", [
    ("10.0.0.1:6379", "10.0.0.1", 6379),
    ("ray://head.cluster:10001", "head.cluster", 10001),
    ("[::1]:6379", "::1", 6379),
])
def test_an_address_is_host_and_port(address, host, port):
    assert backend.host_port(address) == (host, port)


@pytest.mark.parametrize("address", ["head", "head:", ":6379", "head:0", "head:port",
                                     "head:70000"])
def test_a_malformed_address_is_refused(address):
    with pytest.raises(ValueError, match="must be HOST:PORT"):
        backend.host_port(address)


def test_a_refused_address_is_unreachable_at_once_and_a_listening_one_passes():
    with socket.socket() as free:  # a port nobody listens on
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    with pytest.raises(ValueError, match=r"unreachable \(Connection refused\)"):  # not a
        backend.check_reachable(f"127.0.0.1:{port}")  # timeout: told at once
    with socket.create_server(("127.0.0.1", 0)) as server:
        backend.check_reachable(f"127.0.0.1:{server.getsockname()[1]}")
