"""Test-only fault injection for the Dask sweep tests: a worker plugin that makes chunks kill
their own worker process.

The package ships no hook for this. `KillFilePlugin`, registered on a cluster by the test
only, wraps `cislunar_nav.trade.sweeps._run_chunk` inside each worker process (tasks name the
function by module and name, so the worker runs the wrapper): when the file `path` exists, a
chunk reads it and kills its worker, on every chunk ("always") or only in the one chunk that
manages to delete the file ("once"). The scheduler hands the plugin to workers that start
later too, so a restarted worker carries it. This module is pickled by value
(`cloudpickle.register_pickle_by_value`): the workers need not import ``tests``.
"""

from __future__ import annotations

import os
from typing import Any

from distributed import WorkerPlugin


def kill_if_told(path: str) -> None:
    """Kill this process (exit code 70) when `path` exists; "once" deletes it first."""
    try:
        with open(path, encoding="utf-8") as f:
            mode = f.read().strip()
        if mode == "once":
            os.remove(path)
    except FileNotFoundError:
        return
    os._exit(70)


class KillFilePlugin(WorkerPlugin):  # type: ignore[misc]
    """Wraps the sweep's chunk runner in every worker with `kill_if_told(path)`."""

    name = "cislunar-nav-test-kill-file"

    def __init__(self, path: os.PathLike[str] | str) -> None:
        self.path = str(path)

    def setup(self, worker: Any) -> None:
        from cislunar_nav.trade import sweeps

        real = getattr(sweeps._run_chunk, "__wrapped__", sweeps._run_chunk)
        path = self.path

        def run_chunk(*args: Any) -> Any:
            kill_if_told(path)
            return real(*args)

        run_chunk.__wrapped__ = real  # type: ignore[attr-defined]
        sweeps._run_chunk = run_chunk
