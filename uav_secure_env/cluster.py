"""Connecting to Ray for the sweeps (``python -m solvers suite --ray``, ``train.py --seeds --ray``), with a time limit.

``ray.init(address=...)`` retries for ever when nothing answers at the address, and where something answers that is
not a Ray cluster it may wait as long; without a local ``~/.ray`` it fails at once but blames token authentication.
:func:`start_ray` first opens a plain TCP connection to the address (:data:`PROBE_TIMEOUT_S`), so a wrong or dead
address is one line naming it, then gives ``ray.init`` :data:`CONNECT_TIMEOUT_S` to connect and reports what it
says in one line. Ray is an optional
dependency (``pip install -e '.[ray]'``), imported here only when asked for.
"""

from __future__ import annotations

import logging
import re
import socket
import threading

__all__ = ["CONNECT_TIMEOUT_S", "PROBE_TIMEOUT_S", "start_ray"]

#: Seconds the plain TCP connection to a cluster's address may take before the address is called unreachable.
PROBE_TIMEOUT_S = 5.0
#: Seconds ``ray.init`` may take to start a local instance or join a cluster.
CONNECT_TIMEOUT_S = 60.0


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of ``HOST:PORT`` or ``ray://HOST:PORT``; None for Ray's own words (``auto``, ``local``)."""
    if address in ("auto", "local"):
        return None
    bare = address.removeprefix("ray://")
    host, sep, port = bare.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--ray {address}: expected HOST:PORT, ray://HOST:PORT or auto (a cluster's address), or a "
                         "bare --ray for a Ray instance started here")
    return host.strip("[]"), int(port)


def start_ray(address: str | None, num_cpus: int | None = None, *, timeout_s: float = CONNECT_TIMEOUT_S) -> bool:
    """Start a local Ray instance (``address`` None; ``num_cpus`` CPUs, None: all) or join the cluster at
    ``address``. Returns whether this call started the session (the caller shuts it down at the end); a session
    that is already running is used as it is. Raises ValueError, one line: Ray missing, an address of the wrong form,
    nothing answering there, or no connection within ``timeout_s``.

    The connection to a cluster is made in a helper thread that this one waits for at most ``timeout_s``; a local
    instance is started in this thread, since Ray ends the processes it starts when their starting thread ends."""
    try:
        import ray
    except ImportError:
        raise ValueError("--ray: Ray is not installed; pip install -e '.[ray]'") from None
    if ray.is_initialized():
        return False
    if not address:  # a local instance: no network to wait for; in this thread, which its processes live as long as
        ray.init(num_cpus=num_cpus)
        return True
    target = _host_port(address)
    if target is not None:
        try:
            socket.create_connection(target, timeout=PROBE_TIMEOUT_S).close()
        except OSError as exc:
            why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or type(exc).__name__)
            raise ValueError(f"--ray {address}: nothing answers at {target[0]}:{target[1]} ({why}); start a cluster "
                             "there (ray start --head) or leave the address out for a Ray instance started here") \
                from None
    outcome: list[BaseException | None] = []

    def connect() -> None:
        try:
            ray.init(address=address)
            outcome.append(None)
        except BaseException as exc:  # noqa: BLE001 -- reported by the caller's thread
            outcome.append(exc)

    hint = f"; is {address} a Ray cluster's address (ray start --head prints it)?"
    note = _NotMainThreadNote()
    logging.getLogger("ray._private.worker").addFilter(note)
    try:  # in a thread, so that a connection that never comes cannot hold this one; a driver starts no processes
        thread = threading.Thread(target=connect, name="ray-init", daemon=True)
        thread.start()
        thread.join(timeout_s)
    finally:
        logging.getLogger("ray._private.worker").removeFilter(note)
    if not outcome:
        raise ValueError(f"--ray {address}: Ray did not connect within {timeout_s:g} s{hint}")
    if outcome[0] is not None:
        exc = outcome[0]
        first = re.split(r"(?<=\.)\s", " ".join(str(exc).split()))[0] or type(exc).__name__  # its first sentence
        raise ValueError(f"--ray {address}: Ray could not connect ({type(exc).__name__}: {first}){hint}") from None
    return True


class _NotMainThreadNote(logging.Filter):
    """While ``ray.init`` runs: drops its progress notes (the command prints its own header, naming the address) and
    its warning that outside the main thread it sets no SIGTERM handler (the command keeps its own handlers)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.WARNING and "not the main thread" not in record.getMessage()
