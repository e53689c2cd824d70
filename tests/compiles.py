"""Counting the programs a test makes ready to run (`jax.monitoring`'s backend-compile events,
which fire for a compilation and for a load from the persistent compilation cache alike)."""

import jax

EVENT = "/jax/core/compile/backend_compile_duration"


class Compiles:
    """While active, `names` lists the function name of every program XLA compiles."""

    def __enter__(self):
        self.names: list[str] = []
        jax.monitoring.register_event_duration_secs_listener(self._listen)
        return self

    def _listen(self, event, duration, fun_name="", **kwargs):
        if event == EVENT:
            self.names.append(fun_name)

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listen)

    @property
    def count(self) -> int:
        return len(self.names)
