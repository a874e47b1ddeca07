"""The mixed H2/H∞ trade curve of the paper scenario as a figure (issue 14, item 4):
``python -m benchmarks.trade_curve [n_runs] [out.png]``, a few minutes (k = 1.2's synthesis is
most of it).

Mixed designs minimize the H2 bound subject to γ ≤ k γ* (`guaranteed_cost.synthesize_mixed`,
loop-noise weights, surface polytope), k = 1.2, 1.5, 2, 5, and the pure H2 design, each run
`n_runs` times on the 3-TU paper scenario (`guaranteed_cost.trade_curve`, seed 0 on, the
scenario's initial error). Prints the table and writes the figure
(`guaranteed_cost.plot_trade_curve`; default docs/trade_curve.png). Nothing is asserted.
"""

from __future__ import annotations

import sys
from pathlib import Path

from cislunar_nav import guaranteed_cost as gc
from cislunar_nav.simulation import Scenario


def main(n_runs: int = 20, out: str = "docs/trade_curve.png") -> None:
    curve = gc.trade_curve(Scenario.paper(), (1.2, 1.5, 2.0, 5.0), n_runs=n_runs)
    print(curve.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    fig = gc.plot_trade_curve(curve)
    fig.axes[0].set_title(f"Mixed H2/H∞ on the paper scenario, 3 TU, {n_runs} runs")
    fig.tight_layout()
    fig.savefig(Path(out), dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 20, *args[1:2])
