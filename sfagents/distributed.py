"""Joining a multi-process run (`jax.distributed`) and watching that every peer is alive.

Where the coordinator address, the number of processes and this process's id
come from, first found wins:

  1. flags: `--coordinator_address=HOST:PORT --num_processes=N --process_id=I`;
  2. environment: `SFAGENTS_COORDINATOR` or `JAX_COORDINATOR_ADDRESS`,
     `JAX_NUM_PROCESSES`, `JAX_PROCESS_ID`;
  3. SLURM: `SLURM_NTASKS` and `SLURM_PROCID`; with no address given, JAX's own
     cluster detection picks the first node of the job step.

One process (none of these, or N = 1) starts nothing. On CPU the processes'
collectives go over gloo (TCP). Processes that do not all join within the timeout end
with one line and exit status `EXIT_PEER_LOST`.

Faults: each process writes a heartbeat counter to the coordinator's key-value
store every `timeout / 10` seconds and reads its peers'. A peer whose counter
has not moved for `timeout` seconds, or a coordinator that cannot be reached
for that long, ends this process at once with one line on stderr and exit
status `EXIT_PEER_LOST`, whatever the main thread is blocked in (a collective
with a dead peer would wait forever). JAX's own heartbeat is set longer, so
the watchdog's clear message comes first.

JAX has no public handle for the key-value store or for the client's fatal-error
callback: both come from `sfagents.runtime.jax_private`. On a JAX without them the run
still joins and runs, with a warning: no watchdog (a dead peer can leave a process
waiting), JAX's own abort on fatal service errors, and barriers without a time limit.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Mapping
from typing import NamedTuple

from sfagents.runtime import jax_private

EXIT_PEER_LOST = 3
_KEY = "sfagents/heartbeat/{}"


class DistributedError(ValueError):
    """Cluster flags or variables that do not describe a run (reported in one line)."""


class Cluster(NamedTuple):
    """coordinator: "host:port", or None for JAX's cluster detection (SLURM)."""

    coordinator: str | None
    num_processes: int
    process_id: int


def _int(name: str, value) -> int | None:
    if value is None or value == "":
        return None
    try:
        return int(value)
    except (TypeError, ValueError):
        raise DistributedError(f"{name}={value!r} is invalid: allowed an int") from None


def resolve(
    coordinator: str | None,
    num_processes: int | None,
    process_id: int | None,
    environ: Mapping[str, str] = os.environ,
) -> Cluster | None:
    """The cluster from flags, then environment variables; None for a single process."""
    coordinator = (
        coordinator or environ.get("SFAGENTS_COORDINATOR") or environ.get("JAX_COORDINATOR_ADDRESS")
    )
    n = num_processes
    n = n if n is not None else _int("JAX_NUM_PROCESSES", environ.get("JAX_NUM_PROCESSES"))
    n = n if n is not None else _int("SLURM_NTASKS", environ.get("SLURM_NTASKS"))
    i = process_id
    i = i if i is not None else _int("JAX_PROCESS_ID", environ.get("JAX_PROCESS_ID"))
    i = i if i is not None else _int("SLURM_PROCID", environ.get("SLURM_PROCID"))
    if n is None or n == 1:
        if coordinator and n is None:
            raise DistributedError(
                f"--coordinator_address={coordinator!r} needs --num_processes (or "
                "JAX_NUM_PROCESSES): allowed an int >= 1"
            )
        return None
    if n < 1:
        raise DistributedError(f"--num_processes={n} is invalid: allowed an int >= 1")
    if i is None or not 0 <= i < n:
        raise DistributedError(
            f"--process_id={i!r} is invalid: allowed 0..{n - 1} (or JAX_PROCESS_ID, SLURM_PROCID)"
        )
    if not coordinator and "SLURM_NTASKS" not in environ:
        raise DistributedError(
            "--coordinator_address is required with --num_processes > 1: allowed host:port "
            "of process 0 (or SFAGENTS_COORDINATOR, JAX_COORDINATOR_ADDRESS)"
        )
    if coordinator:
        host, _, port = coordinator.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise DistributedError(
                f"--coordinator_address={coordinator!r} is invalid: allowed host:port of "
                "process 0, the port an int 1..65535"
            )
    return Cluster(coordinator, n, i)


def initialize(cluster: Cluster, timeout: float) -> Watchdog:
    """Joins the cluster (before JAX touches a device) and starts the peer watchdog."""
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    auto = cluster.coordinator is None
    # By default JAX's client aborts with a stack trace on the service's fatal errors; with
    # this handler the process prints one line and exits EXIT_PEER_LOST.
    try:
        with jax_private.fatal_errors_to(_service_error):
            jax.distributed.initialize(
                coordinator_address=cluster.coordinator,
                num_processes=None if auto else cluster.num_processes,
                process_id=None if auto else cluster.process_id,
                initialization_timeout=max(int(timeout), 1),
                heartbeat_timeout_seconds=int(timeout) + 30,
                shutdown_timeout_seconds=max(int(timeout), 1),
            )
    except Exception as error:  # noqa: BLE001 - JAX raises what its C++ client threw
        text = " ".join(str(error).split())[:200]
        lost(
            f"process {cluster.process_id}: joining the {cluster.num_processes} processes "
            f"failed ({type(error).__name__}: {text}); a peer that has not joined within "
            f"--peer_timeout={timeout:g} s ends it: start the same command on every "
            "process, each with its own --process_id"
        )
    client = jax_private.distributed_client()
    watchdog = Watchdog(client, jax.process_index(), jax.process_count(), timeout)
    if client is None:  # a JAX without the private handle: no heartbeats to watch
        print(
            "warning: this JAX exposes no coordination client: the peer watchdog is off, so "
            "a dead peer can leave this process waiting",
            file=sys.stderr,
            flush=True,
        )
    else:
        watchdog.start()
    return watchdog


def _service_error(status) -> None:
    import jax

    text = " ".join(str(status).split())[:300]
    lost(
        f"process {jax.process_index()}: the JAX distributed service reports a fatal error "
        f"({text}); a peer process or the coordinator died. Rerun the same command on every "
        "process to resume from the last checkpoint"
    )


def barrier(name: str, timeout: float) -> None:
    """Waits until every process gets here: at most `timeout` seconds, then raises, through
    the coordination client; without it (`runtime.jax_private`), JAX's public device sync,
    which has no time limit."""
    client = jax_private.distributed_client()
    if client is None:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(f"sfagents/{name}")
        return
    client.wait_at_barrier(f"sfagents/{name}", int(timeout * 1000))


def lost(message: str) -> None:
    """One line on stderr and exit at once (threads and blocked collectives included)."""
    print(f"error: {message}", file=sys.stderr, flush=True)
    os._exit(EXIT_PEER_LOST)


class Watchdog:
    """Heartbeats to the key-value store; ends the process when a peer falls silent.

    `on_lost` (default `lost`) receives the one-line message; tests replace it.
    """

    def __init__(self, client, process_id: int, num_processes: int, timeout: float, on_lost=lost):
        self.client, self.process_id, self.num_processes = client, process_id, num_processes
        self.timeout, self.on_lost = float(timeout), on_lost
        self.interval = max(min(self.timeout / 10, 2.0), 0.05)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="sfagents-watchdog", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def _loop(self) -> None:
        beat, now = 0, time.monotonic()
        seen = {p: (None, now) for p in range(self.num_processes) if p != self.process_id}
        last_ok = now
        while not self._stop.wait(self.interval):
            now = time.monotonic()
            try:
                beat += 1
                self.client.key_value_set(_KEY.format(self.process_id), str(beat), True)
                values = {p: self._peek(p) for p in seen}
                last_ok = now
            except Exception as error:  # noqa: BLE001 - an unreachable coordinator
                if now - last_ok > self.timeout:
                    text = str(error).strip().splitlines()[0] if str(error).strip() else ""
                    return self.on_lost(
                        f"process {self.process_id}: the coordinator (process 0) has not "
                        f"answered for {self.timeout:g} s ({text}); stopping. Rerun the same "
                        "command on every process to resume from the last checkpoint"
                    )
                continue
            for peer, value in values.items():
                old, when = seen[peer]
                if value != old:
                    seen[peer] = (value, now)
                elif now - when > self.timeout:
                    return self.on_lost(
                        f"process {self.process_id}: process {peer} of {self.num_processes} "
                        f"sent no heartbeat for {self.timeout:g} s (it died or hangs); "
                        "stopping. Rerun the same command on every process to resume from "
                        "the last checkpoint"
                    )

    def _peek(self, peer: int) -> str | None:
        try:
            return self.client.key_value_try_get(_KEY.format(peer))
        except Exception as error:  # noqa: BLE001
            if "NOT_FOUND" in str(error) or "not found" in str(error).lower():
                return None  # not started beating yet
            raise
