"""Where the runs of a reproduction execute: one after another in this process, or as Ray tasks.

A backend is a callable `backend(jobs, work, told)`: it calls `work(run, folder)` for every
`(run, folder)` of `jobs` and `told(run)` as each one finishes (in the order they finish).
`work` writes everything a run produces into its folder and must be deterministic for a run
(training is, for a seed), so every backend leaves the same files.

`local` is the loop; `processes(n)` runs up to n jobs at once in spawned processes of this
machine (the default of `hybridhrl reproduce`: one per CPU). `ray_backend(address)` (a context
manager; Ray is the optional extra `hybridhrl[ray]`) connects to the cluster at `address`, or
starts a local Ray instance when it is None, and yields a backend that submits each job as one
Ray task of `RUN_CPUS` CPU and tells of each as it finishes (`ray.wait`). On a cluster every
node must import the same hybridhrl (install it on the nodes: `check_workers` compares each
node's source with ours before any job) and see the reproduction folder at the same path (a
shared filesystem).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import socket
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import hybridhrl
from hybridhrl.evaluate.exported import source_digest

RAY_HINT = "pip install 'hybridhrl[ray]'"
RUN_CPUS = 1  # CPUs a Ray task of one run reserves (its seeds train side by side, vmapped)
CONNECT_TIMEOUT_S = 3.0  # [s] how long a cluster address may take to accept a connection
WORKER_TIMEOUT_S = 120.0  # [s] how long the workers may take to start and report their source

Backend = Callable[[Sequence[tuple], Callable, Callable], None]


def local(jobs, work, told) -> None:
    """Run the jobs one after another in this process."""
    for run, folder in jobs:
        work(run, folder)
        told(run)


def default_jobs() -> int:
    """How many runs `processes` runs at once by default: one per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def processes(n: int) -> Backend:
    """A backend that runs up to `n` jobs at once, each in its own (spawned) process; `n` = 1
    is `local`. Tells of each job as it finishes; on an error or an interrupt the jobs not
    started are dropped, the running ones finish (their state.ckpt lets the next call resume
    any that stopped), and the first error is raised as itself."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"jobs = {n!r} must be an integer >= 1")
    if n == 1:
        return local

    def backend(jobs, work, told) -> None:
        if len(jobs) <= 1:
            return local(jobs, work, told)
        import concurrent.futures as cf
        import multiprocessing

        # spawn, not fork: a forked JAX runtime deadlocks.
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=min(n, len(jobs)), mp_context=ctx) as pool:
            pending = {pool.submit(_call, work, run, Path(folder).absolute()): run
                       for run, folder in jobs}
            try:
                for future in cf.as_completed(pending):
                    future.result()  # the job's own exception, re-raised here
                    told(pending[future])
            finally:
                for future in pending:
                    future.cancel()

    return backend


def host_port(address: str) -> tuple[str, int]:
    """('host', port) of a Ray address 'host:port' or 'ray://host:port'; ValueError else."""
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--address {address!r} must be HOST:PORT or ray://HOST:PORT "
                         "(e.g. 10.0.0.1:6379, the head node's GCS address)")
    return host.strip("[]"), int(port)


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """ValueError unless something accepts a TCP connection at `address` within `timeout_s`
    (Ray itself retries a dead address for minutes before it gives up)."""
    host, port = host_port(address)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__.replace("Error", " error")
        raise ValueError(f"--address {address!r} is unreachable ({reason}): start the cluster "
                         "(`ray start --head` on its head node) or correct the address") from None


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ImportError(f"--backend ray needs Ray: {RAY_HINT}") from None
    return ray


@contextlib.contextmanager
def ray_backend(address: str | None = None, num_cpus: int | None = None) -> Iterator[Backend]:
    """Connect to the Ray cluster at `address` (or start a local instance of `num_cpus` CPUs,
    default all) and yield a backend running each job as a Ray task; a Ray this call started
    is shut down on exit. A Ray already initialised in this process is used as it is."""
    ray = _import_ray()
    started = not ray.is_initialized()
    if started:
        if address is not None:
            check_reachable(address)
        try:
            with warnings.catch_warnings():
                # Ray starts its processes with fork+exec, which JAX's fork warning cannot tell
                # from a bare fork; nothing of JAX runs in the child.
                warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
                ray.init(**({"address": address} if address else
                            {"address": "local", "num_cpus": num_cpus,
                             "include_dashboard": False}), logging_level=logging.WARNING)
        except (ConnectionError, RuntimeError) as err:
            where = f"connect to --address {address!r}" if address else "start a local instance"
            raise ValueError(f"Ray could not {where} ({_first_line(err)})") from None
    try:
        check_workers(ray)
        yield lambda jobs, work, told: _run_on_ray(ray, jobs, work, told)
    finally:
        if started:
            ray.shutdown()


def check_workers(ray, expected: str | None = None, timeout_s: float = WORKER_TIMEOUT_S) -> None:
    """ValueError unless a worker on every node of the cluster runs the source `expected`
    (default: this process's): the same code gives the same results."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    expected = source_digest() if expected is None else expected
    probe = ray.remote(num_cpus=0)(source_digest)
    nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive")]
    refs = [probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n, soft=False))
            .remote() for n in nodes]
    try:
        digests = ray.get(refs, timeout=timeout_s)
    except ray.exceptions.RayError as err:  # a node cannot import it, or never answered
        raise ValueError(f"the Ray workers cannot run this hybridhrl ({_first_line(err)}): install "
                         f"hybridhrl {hybridhrl.__version__} on every node") from None
    others = [n for n, d in zip(nodes, digests, strict=True) if d != expected]
    if others:
        raise ValueError(f"{len(others)} of {len(nodes)} Ray node(s) run another hybridhrl "
                         "than this one (its source differs): install this one on every node")


def _first_line(err: BaseException, limit: int = 160) -> str:
    """The first line of a (Ray) error, or of the task error it wraps, without colour codes."""
    err = getattr(err, "cause", None) or err
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(err)).strip()
    line = text.splitlines()[0] if text else type(err).__name__
    return line if len(line) <= limit else line[:limit - 3] + "..."


def _call(work, run, folder) -> None:
    """One job in a worker process or Ray task (module-level: workers import it by name)."""
    work(run, folder)


def _run_on_ray(ray, jobs, work, told) -> None:
    """Submit every job at once; tell of each as it finishes; cancel the rest on an error or
    an interrupt (their `state.ckpt` lets the next call resume them)."""
    task = ray.remote(num_cpus=RUN_CPUS)(_call)
    # A worker's working folder is not ours: give it absolute paths.
    pending = {task.remote(work, run, Path(folder).absolute()): run for run, folder in jobs}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                run = pending.pop(ref)  # finished: never cancelled (see below)
                try:
                    ray.get(ref)
                except ray.exceptions.RayTaskError as err:  # the task's own exception
                    cause = getattr(err, "cause", None)
                    raise (cause if isinstance(cause, Exception) else err) from err
                told(run)
    finally:
        # Cancelling a task whose reply is arriving aborts this process in Ray 2.61 (a race
        # of cancel with the task's completion: "Tried to complete task that was not
        # pending", ray-project/ray#54846): only tasks not yet finished are cancelled.
        if pending:
            _, running = ray.wait(list(pending), num_returns=len(pending), timeout=0)
            for ref in running:
                ray.cancel(ref)
