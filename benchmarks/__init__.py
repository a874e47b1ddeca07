"""``make bench``: the package's speed against the tools analysts use (``python -m benchmarks``).

Outside the installed package on purpose: nothing here is part of the API, and heyoka, the
peer integrator, is a bench-only dependency. Nothing is asserted; the figures are reported.
"""
