"""Every public name of the package is documented the numpydoc way (python-control's
docstrings_test does the same): functions and methods with parameters have a Parameters
section and every one says what it Returns; classes say their Parameters or Attributes.
Exceptions and enumerations are documented by their one-line summary and members."""

import enum
import importlib
import inspect
import pkgutil

import pytest

import cislunar_nav as cn


def public_objects():
    """(qualified name, object) of every public callable that a module lists in __all__."""
    names = ["cislunar_nav"] + [
        m.name
        for m in pkgutil.walk_packages(cn.__path__, "cislunar_nav.")
        if "._" not in m.name and not m.name.endswith("__main__")
    ]
    seen, out = set(), []
    for module_name in names:
        module = importlib.import_module(module_name)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if inspect.ismodule(obj) or not callable(obj) or id(obj) in seen:
                continue
            seen.add(id(obj))
            out.append((f"{module_name}.{name}", obj))
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if not attr.startswith("_") and inspect.isfunction(member):
                        out.append((f"{module_name}.{name}.{attr}", member))
    return out


def missing_sections(obj) -> list[str]:
    doc = inspect.getdoc(obj) or ""
    if not doc.strip():
        return ["a docstring"]
    if inspect.isclass(obj):
        if issubclass(obj, (BaseException, enum.Enum)):
            return []
        return [] if ("Parameters" in doc or "Attributes" in doc) else ["Parameters/Attributes"]
    try:
        params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
    except (TypeError, ValueError):
        params = []
    need = []
    if params and "Parameters" not in doc:
        need.append("Parameters")
    if "Returns" not in doc and "Yields" not in doc:
        need.append("Returns")
    return need


OBJECTS = public_objects()


def test_the_walk_finds_the_api():
    names = {n for n, _ in OBJECTS}
    assert len(OBJECTS) > 100
    for name in (
        "cislunar_nav.propagate",
        "cislunar_nav.synthesis.synthesize",
        "cislunar_nav.Cr3bp",
    ):
        assert name in names, name


@pytest.mark.parametrize("name, obj", OBJECTS, ids=[n for n, _ in OBJECTS])
def test_public_name_has_numpydoc_sections(name, obj):
    missing = missing_sections(obj)
    assert not missing, f"{name} lacks {', '.join(missing)}"
