"""Running a crash candidate in its own interpreter, so that an abort, a runaway allocation or
a hang cannot take pytest down: a memory cap (RLIMIT_AS) and a timeout."""

import resource
import subprocess
import sys

#: Address-space cap of the child interpreter (bytes): far above what any test needs, far
#: below what the machine has.
MEMORY_CAP = 4 * 2**30


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def run_python(code: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """Run `code` with this interpreter under the memory cap; its output is captured."""
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_cap_memory,
    )
