"""The only place sfagents reaches into JAX's private modules (`jax._src`): the fault
handling of multi-process runs (sfagents/distributed.py) and the threefry lowering
(`threefry`). JAX has no public handle for any of them; each degrades, instead of
failing, on a JAX where the private name is gone (tests simulate that).

- `distributed_client()`: the coordination service's client (its key-value store and
  barriers carry the peer watchdog's heartbeats); None when gone or not connected.
- `fatal_errors_to(callback)`: while JAX connects, the client reports the service's fatal
  errors (a dead coordinator, a peer it declared dead) to `callback`; when gone it does
  nothing, and JAX's C++ client aborts the process with a stack trace instead.
- `threefry_lowering()`: what registering the unrolled threefry2x32 lowering takes; None
  when gone (the rolled loop stays: the same bits, compiled later).

Importing this module imports no JAX.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable


def distributed_client():
    """JAX's distributed runtime client, or None (not connected, or no private handle)."""
    try:
        from jax._src import distributed
    except ImportError:
        return None
    return getattr(getattr(distributed, "global_state", None), "client", None)


@contextlib.contextmanager
def fatal_errors_to(callback: Callable):
    """Within it, a distributed runtime client that JAX makes calls `callback(status)` on
    the service's fatal errors (`jax.distributed.initialize` has no argument for it, hence
    the patch of the client's factory)."""
    try:
        from jax._src.lib import _jax

        factory = _jax.get_distributed_runtime_client
    except (ImportError, AttributeError):
        yield
        return

    def with_handler(*args, **kwargs):
        return factory(*args, missed_heartbeat_callback=callback, **kwargs)

    _jax.get_distributed_runtime_client = with_handler
    try:
        yield
    finally:
        _jax.get_distributed_runtime_client = factory


def threefry_lowering():
    """(register, primitive, rule): JAX's `mlir.register_lowering`, the threefry2x32
    primitive and its unrolled lowering rule; None where a JAX release has moved them."""
    try:
        from jax._src.interpreters import mlir
        from jax._src.random import threefry2x32
    except ImportError:
        return None
    rule = getattr(threefry2x32, "_threefry2x32_lowering_rule", None)
    primitive = getattr(threefry2x32, "threefry2x32_p", None)
    register = getattr(mlir, "register_lowering", None)
    if rule is None or primitive is None or register is None:
        return None
    return register, primitive, rule
