"""The shape of the code: the Rust core's modules depend on each other without cycles (a
module's `use crate::…` lines are its dependencies), so each can be read and tested from the
bottom up. The binding layer (src/python/) sits on top and is left out."""

import re
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"


def core_dependencies() -> dict[str, set[str]]:
    """Top-level core module → the top-level core modules it uses."""
    graph: dict[str, set[str]] = {}
    for path in SRC.rglob("*.rs"):
        rel = path.relative_to(SRC)
        if rel.parts[0] == "python" or rel.name == "lib.rs":
            continue
        module = rel.parts[0].removesuffix(".rs")
        text = path.read_text()
        # Test modules may use anything (they are not part of the dependency order).
        text = text.split("#[cfg(test)]", 1)[0]
        # Comments (doc links to other modules) are not dependencies.
        text = "\n".join(line.split("//", 1)[0] for line in text.splitlines())
        used = set(re.findall(r"crate::([a-z_0-9]+)", text)) - {module}
        graph.setdefault(module, set()).update(used)
    return graph


def test_core_modules_form_no_cycle():
    graph = core_dependencies()
    assert {"dynamics", "integration", "model", "sensing", "pcrlb", "filters"} <= set(graph)
    try:
        order = list(TopologicalSorter(graph).static_order())
    except CycleError as e:
        raise AssertionError(f"a cycle among the core modules: {e.args[1]}") from None
    # The layers the package is built on, bottom first.
    for low, high in [
        ("ode", "dynamics"),
        ("dynamics", "integration"),
        ("range_box", "model"),
        ("range_box", "sensing"),
        ("sensing", "pcrlb"),
        ("disturbance", "filters"),
    ]:
        assert order.index(low) < order.index(high), (low, high)
    assert "filters" not in graph["pcrlb"]
    assert "integration" not in graph["dynamics"]
    assert "model" not in graph["sensing"]


def test_bad_input_is_always_an_input_error():
    """One error vocabulary: the package raises `InputError` (a ValueError) for bad input,
    never a bare ValueError that callers could not tell from NumPy's own."""
    pkg = SRC.parent / "python" / "cislunar_nav"
    offenders = [
        f"{p.relative_to(pkg)}:{i}"
        for p in sorted(pkg.rglob("*.py"))
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if re.search(r"\braise ValueError\(", line)
    ]
    assert not offenders, offenders
    import cislunar_nav as cn

    assert issubclass(cn.InputError, ValueError)
