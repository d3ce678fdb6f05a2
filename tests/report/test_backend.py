"""The backends of a reproduction: the local loop, and the checks done before Ray connects
(the Ray backend itself runs in test_reproduce.py, beside the local results it must equal)."""

from __future__ import annotations

import socket
from types import SimpleNamespace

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


class _TaskError(Exception):
    """What the stand-in Ray raises for a task's own exception (RayTaskError's `cause`)."""

    def __init__(self, cause):
        super().__init__(str(cause))
        self.cause = cause


class _Ray:
    """Ray's task API, enough for `_run_on_ray`: jobs named 'fail...' finish with an error at
    once, 'ok...' finish at once, 'slow...' never finish; it records what is cancelled."""

    exceptions = SimpleNamespace(RayTaskError=_TaskError)

    def __init__(self):
        self.cancelled = []

    def remote(self, num_cpus):
        return lambda call: SimpleNamespace(remote=lambda work, run, folder: run)

    def wait(self, refs, num_returns=1, timeout=None):
        ready = [r for r in refs if not r.startswith("slow")]
        if timeout is None:  # blocks until `num_returns` are ready and returns those
            assert len(ready) >= num_returns, "the stand-in would wait forever"
            ready = ready[:num_returns]
        return ready, [r for r in refs if r not in ready]

    def get(self, ref):
        if ref.startswith("fail"):
            raise _TaskError(ValueError(f"{ref} failed"))

    def cancel(self, ref):
        self.cancelled.append(ref)


def test_on_a_task_error_only_the_unfinished_tasks_are_cancelled():
    """Cancelling a task whose reply is arriving aborts the driver in Ray 2.61 (it crashed a CI
    worker): a finished task, failed or not, is never cancelled; the running ones are."""
    ray, told = _Ray(), []
    jobs = [("ok-a", "a"), ("fail-b", "b"), ("slow-c", "c"), ("ok-d", "d")]
    with pytest.raises(ValueError, match="fail-b failed"):  # the task's error, as raised
        backend._run_on_ray(ray, jobs, None, told.append)
    assert told == ["ok-a"] and ray.cancelled == ["slow-c"]
    ray, told = _Ray(), []
    backend._run_on_ray(ray, [("ok-a", "a"), ("ok-b", "b")], None, told.append)
    assert told == ["ok-a", "ok-b"] and ray.cancelled == []
