"""The fuzz suite (issue 19, item 6): hypothesis examples against every public function and
CLI command, grouped by sub-package (targets and strategies: tests/fuzz_targets.py,
tests/fuzz_strategies.py).

Each group runs in its own interpreter under the 4 GiB address-space cap of tests/isolation.py,
so an abort, a runaway allocation or a hang fails this test (naming the last example tried)
instead of taking pytest down. An example passes when the call returns a valid result or
raises one of the package's documented errors; see tests/fuzz_strategies.py for the rule.

`make test` runs the derandomized "ci" profile (the same examples each run); `make fuzz` sets
CISLUNAR_NAV_FUZZ_PROFILE=fuzz for a random, 24 times longer run.
"""

import os
import textwrap

import pytest

from .fuzz_targets import GROUPS
from .isolation import run_python

PROFILE = os.environ.get("CISLUNAR_NAV_FUZZ_PROFILE", "ci")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TIMEOUT = {"ci": 600, "fuzz": 6 * 3600}[PROFILE]


@pytest.mark.parametrize("group", sorted(GROUPS))
def test_fuzz(group):
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {ROOT!r})
        from tests.fuzz_targets import main
        main({group!r}, {PROFILE!r})
        """
    )
    p = run_python(code, timeout=TIMEOUT)
    last = [ln for ln in p.stderr.splitlines() if ln.startswith("CASE ")][-1:]
    assert p.returncode == 0, (
        f"exit {p.returncode}; last example: {last}\n{p.stdout[-6000:]}\n{p.stderr[-3000:]}"
    )
    ok = [ln for ln in p.stdout.splitlines() if ln.startswith("FUZZ-OK ")]
    assert len(ok) == len(GROUPS[group]()), p.stdout
