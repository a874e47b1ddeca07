"""Filter names: one key per filter in every table, and the one label figures and people read.

Every table the package writes (`trade.monte_carlo`, `trade.sweep`, `trade.summary`, the
Parquet files, `robustness.stress_suite`, `robustness.bakeoff`, `analysis.compare`,
`reproduce`) names a filter twice, in two columns side by side:

- ``filter``, the key: the name a study is asked for (``"ekf"``, ``"ukf"``,
  ``"hinf:<design>"``, ``"est:<estimator>"``), and in `reproduce` ``"hinf:paper"``,
  ``"hinf:noise"``, ``"h2:certified"``, ``"h2:scheduled"``; select and join tables on it;
- ``label``, what a reader sees, derived from the key by `label` alone (``"H∞ (paper)"``,
  ``"EKF"``, ``"EKF+DMC"``, ``"H2 (certified)"``); figure legends and the CLI print it.

Where users pass names (the filters of a study, `reproduce`'s ``filters_to_run``), `filter_key`
also takes the older spellings (``"H∞ paper"``, ``"EKF"``, a label) and gives the key.
"""

from __future__ import annotations

import re

__all__ = ["ALIASES", "LABELS", "filter_key", "label"]

#: Labels of the keys that are not built by a rule (`label` builds the others).
LABELS: dict[str, str] = {
    "ekf": "EKF",
    "ukf": "UKF",
    # An observer whose design has no name (`filters.HinfObserver`'s default name, "H∞").
    "hinf": "H∞",
    "hinf:paper": "H∞ (paper)",
    "hinf:noise": "H∞ (noise)",
    # The paper-weighted design at the sensor rate, no disk (`discrete_synthesis`, `reproduce`).
    "hinf:sampled": "H∞ (sampled)",
    # The paper-weighted design with three Gauss–Markov acceleration states (`synthesis`).
    "hinf:paper+dmc": "H∞ (paper)+DMC",
    "h2:certified": "H2 (certified)",
    # The certified design with three Gauss–Markov acceleration states (`guaranteed_cost`).
    "h2:certified+dmc": "H2 (certified)+DMC",
    "h2:scheduled": "H2 (scheduled)",
    # One certified gain on each of 4 arcs of the orbit (`arc_scheduled`, `reproduce`).
    "h2:arcs": "H2 (4 arcs)",
    # The gain continuous along the orbit, on its clock (`periodic_h2`, `reproduce`).
    "h2:periodic": "H2 (periodic)",
    # The H2 bound under γ ≤ 2 γ* (`guaranteed_cost.synthesize_mixed`, `reproduce`).
    "h2:mixed": "H2/H∞ (mixed)",
    # The per-sample gain at the scenario's Δt (`discrete_synthesis`, `reproduce`).
    "h2:sampled": "H2 (sampled)",
    # The gain over the run's own horizon from P0 (`finite_horizon_h2`, `reproduce`).
    "h2:finite": "H2 (finite horizon)",
    # The EKF with the certified bound on its covariance (`kalman_bound`, `reproduce`).
    "ekf:bounded": "EKF (bounded)",
}

#: Older spellings a user may still pass, and the key each stands for: `reproduce`'s names
#: before the keys (``"H∞ paper"``, ``"H2 certified"``); every label of `LABELS` is accepted as
#: well (`filter_key`).
ALIASES: dict[str, str] = {
    "H∞ paper": "hinf:paper",
    "H∞ noise": "hinf:noise",
    "H2 certified": "h2:certified",
    "H2 scheduled": "h2:scheduled",
}

# A label gives its key back (`filter_key`).
_BY_LABEL = {text: key for key, text in LABELS.items()}

# The keys of named designs and their labels' words ("hinf:paper" → "H∞ (paper)").
_DESIGN_PREFIXES = (("hinf:", "H∞"), ("h2:", "H2"))

# The words of an "est:" key, as the label spells them ("est:ekf+dmc" → "EKF+DMC").
_WORDS = {"ehinf": "ext. H∞", "dmc": "DMC", "ekf": "EKF", "ukf": "UKF", "imm": "IMM"}
_KEY_WORDS = {text: word for word, text in _WORDS.items()}


def label(name: str) -> str:
    """The label of a filter key in tables, figures and the CLI.

    Parameters
    ----------
    name : str
        A key (``"ekf"``, ``"hinf:<design>"``, ``"h2:<design>"``, ``"est:<estimator>"``) or an
        older spelling (`filter_key`).

    Returns
    -------
    str
        `LABELS` where it has the key; ``"H∞ (<design>)"``, ``"H2 (<design>)"``; an estimator's
        words with its base filter in capitals (``"est:ekf+dmc"`` → ``"EKF+DMC"``,
        ``"est:ehinf"`` → ``"ext. H∞"``); any other name unchanged.
    """
    key = filter_key(name)
    if key in LABELS:
        return LABELS[key]
    for prefix, text in _DESIGN_PREFIXES:
        if key.startswith(prefix):
            return f"{text} ({key[len(prefix) :]})"
    if key.startswith("est:"):
        return "+".join(_WORDS.get(p, p) for p in key[4:].split("+"))
    return key


def filter_key(name: str) -> str:
    """The key of a filter name: a key is its own; an older spelling (`ALIASES`) or a label
    (``"EKF"``, ``"H∞ (paper+bounded)"``) gives its key; any other name (an estimate's own
    name) is returned unchanged.

    Parameters
    ----------
    name : str
        The name as a user or a `filters.Estimate` gives it.

    Returns
    -------
    str
        The key.
    """
    name = str(name)
    if name in LABELS:
        return name
    if name in ALIASES:
        return ALIASES[name]
    if name in _BY_LABEL:
        return _BY_LABEL[name]
    # The labels built by the rule of `label`: "H∞ (<design>)", "H2 (<design>)".
    for prefix, text in _DESIGN_PREFIXES:
        if name.startswith(f"{text} (") and name.endswith(")"):
            return prefix + name[len(text) + 2 : -1]
    # An estimator's label: its base filter's words first ("EKF+DMC", "ext. H∞+huber").
    parts = [_KEY_WORDS.get(p, p) for p in name.split("+")]
    if parts[0] in ("ekf", "ukf", "ehinf") and all(re.fullmatch(r"[a-z0-9_]+", p) for p in parts):
        return "est:" + "+".join(parts)
    return name
