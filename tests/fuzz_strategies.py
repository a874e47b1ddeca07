"""Hypothesis strategies and the outcome rule of the fuzz suite (tests/test_fuzz.py).

A target is a public function or command with a good value for each argument; an example
replaces one or two arguments with bad ones of the argument's kind (non-finite, huge, tiny,
negative or zero numbers, bad shapes and dtypes, degenerate boxes, unknown option names) or
with a value of the wrong type. The call must then either return a valid result (the target's
own check, by default: every float in it finite) or raise a clean error:

- values of the right type: only the package's errors (`ACCEPTED`: InputError and the other
  documented package exceptions, OverflowError for an integer beyond the platform's range);
- a value of the wrong type as well: also TypeError and ValueError from Python's own
  conversions (``float("abc")``).

IndexError, AttributeError, KeyError, ZeroDivisionError, numpy's LinAlgError, a Rust panic,
a warning (the examples run with warnings as errors: numpy's overflow warnings are silent
nonsense), a hang or a crash of the interpreter are defects.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import cislunar_nav as cn
from cislunar_nav.trade import SweepError

#: The package's documented errors.
ACCEPTED: tuple[type[BaseException], ...] = (
    cn.InputError,
    cn.SynthesisError,
    cn.IntegrationError,
    cn.SolverError,
    cn.ConvergenceError,
    SweepError,
    OverflowError,
)


class WrongType:
    """A generated value of the wrong type (unwrapped before the call)."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def __repr__(self) -> str:
        return f"WrongType({self.value!r})"


WRONG = st.sampled_from(
    [None, "1", "abc", b"x", [], {}, (), 1j, {"a": 1}, [None], ["a", "b"], object()]
).map(WrongType)

BAD_FLOATS = [
    math.nan,
    math.inf,
    -math.inf,
    1e300,
    -1e300,
    1e30,
    5e-324,
    -5e-324,
    1e-300,
    0.0,
    -0.0,
    -1.0,
    2.0**63,
]
BAD_INTS = [0, -1, 2**31, 2**32, 2**63 - 1, 2**63, 2**64, 2**64 - 1, -(2**63), 10**30]


def real() -> st.SearchStrategy[Any]:
    """A bad real number (or a bool, an int, a wrong type)."""
    return st.one_of(
        st.sampled_from(BAD_FLOATS),
        st.sampled_from(BAD_INTS),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([np.float32(1e38), np.int64(-1)]),
        st.sampled_from([True, False]).map(WrongType),
        WRONG,
    )


def count() -> st.SearchStrategy[Any]:
    """A bad count or index."""
    return st.one_of(
        st.sampled_from(BAD_INTS),
        st.sampled_from([1.5, math.nan, math.inf, -0.5, np.float64(2.0), True, False]).map(
            WrongType
        ),
        st.integers(min_value=-(2**70), max_value=2**70),
        WRONG,
    )


def flag() -> st.SearchStrategy[Any]:
    """A non-boolean where a boolean belongs (``"no"`` must not mean True)."""
    return st.one_of(
        st.sampled_from(["no", "false", "False", 0, 1, 2, 0.0, math.nan]).map(WrongType), WRONG
    )


def option(valid: Sequence[str]) -> st.SearchStrategy[Any]:
    """An unknown option name."""
    near = [v.upper() for v in valid] + [v + " " for v in valid] + [v[:-1] for v in valid if v]
    return st.one_of(st.sampled_from(["", "bogus", "none", *near]), st.text(max_size=8), WRONG)


def _float_arrays(shape: tuple[int, ...]) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(
        np.float64,
        shape,
        elements=st.one_of(
            st.sampled_from(BAD_FLOATS), st.floats(-2.0, 2.0), st.floats(allow_nan=True)
        ),
    )


def array(good: Any) -> st.SearchStrategy[Any]:
    """Bad arrays near `good`: its shape with non-finite, huge or tiny entries, one entry
    changed, wrong shapes, integer, boolean, complex and object dtypes, ragged lists."""
    g = np.asarray(good, dtype=float)
    shape = g.shape
    wrong_shapes = {(), (0,), (1,), (5,), (7,), (6, 1), (1, 6), (2, 3), (0, 6), (3, 5), (2, 2, 6)}
    wrong_shapes.discard(shape)

    def one_entry(v: float) -> np.ndarray:
        a = g.copy()
        if a.size:
            a.flat[0] = v
        return a

    return st.one_of(
        _float_arrays(shape),
        st.sampled_from(BAD_FLOATS).map(one_entry),
        st.sampled_from(sorted(wrong_shapes)).flatmap(_float_arrays),
        st.sampled_from([g.astype(np.int64), g * 1e200, g * 0.0]),
        st.just(g.tolist()),
        st.sampled_from(
            [
                WrongType(g.astype(bool)),
                WrongType(g.astype(complex) + 1j),
                WrongType(g.astype(object)),
                WrongType(g.astype(str)),
                WrongType([[1.0, 2.0], [3.0]]),
            ]
        ),
        WRONG,
    )


def tuple_of(*parts: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """A tuple of the parts' values, marked WrongType as a whole when one part is."""

    def mark(t: tuple[Any, ...]) -> Any:
        if any(isinstance(x, WrongType) for x in t):
            return WrongType(tuple(x.value if isinstance(x, WrongType) else x for x in t))
        return t

    return st.tuples(*parts).map(mark)


def box(good: Sequence[float]) -> st.SearchStrategy[Any]:
    """Degenerate and bad range boxes (r1_min, r1_max, r2_min, r2_max)."""
    a, b, c, d = good
    return st.one_of(
        st.sampled_from(
            [
                (a, a, c, d),
                (b, a, c, d),
                (a, b, d, c),
                (0.0, b, c, d),
                (-1.0, b, c, d),
                (a, math.inf, c, d),
                (math.nan, b, c, d),
                (a, b, c, 1e300),
                (1e-300, 2e-300, c, d),
            ]
        ),
        st.sampled_from([(a, b, c), (a, b, c, d, 1.0), (a, b, c, "x")]).map(WrongType),
        st.tuples(*[st.sampled_from(BAD_FLOATS)] * 4),
        WRONG,
    )


@dataclass
class Target:
    """A function under test: ``call(**kwargs)`` with a good value and a bad-value strategy
    for each argument; `check` validates a returned result."""

    name: str
    call: Callable[..., Any]
    args: dict[str, tuple[Any, st.SearchStrategy[Any]]]
    check: Callable[[Any], None] | None = None
    #: Fraction of the profile's example count (expensive calls get fewer examples).
    weight: float = 1.0
    extra: list[dict[str, Any]] = field(default_factory=list)


def examples(t: Target) -> st.SearchStrategy[dict[str, Any]]:
    """Keyword arguments with one or two of them replaced by bad values."""
    names = list(t.args)

    @st.composite
    def draw(data: Any) -> dict[str, Any]:
        k = data(st.integers(1, min(2, len(names))))
        bad = data(st.lists(st.sampled_from(names), min_size=k, max_size=k, unique=True))
        return {n: data(t.args[n][1]) if n in bad else t.args[n][0] for n in names}

    return draw()


def all_finite(result: Any) -> None:
    """Every float in `result` (arrays, tuples, lists, dicts, dataclass fields) is finite."""
    seen: set[int] = set()

    def walk(v: Any, path: str) -> None:
        if id(v) in seen:
            return
        seen.add(id(v))
        if isinstance(v, (float, np.floating)):
            assert math.isfinite(v), f"{path} = {v!r}"
        elif isinstance(v, np.ndarray):
            if v.dtype.kind in "fc":
                assert np.isfinite(v).all(), f"{path} has non-finite entries"
        elif isinstance(v, dict):
            for k, x in v.items():
                walk(x, f"{path}[{k!r}]")
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                walk(x, f"{path}[{i}]")
        elif hasattr(v, "__dataclass_fields__"):
            for k in v.__dataclass_fields__:
                walk(getattr(v, k), f"{path}.{k}")

    walk(result, "result")


def outcome(t: Target, kwargs: dict[str, Any]) -> None:
    """Calls the target; raises AssertionError on a defect (see the module notes)."""
    wrong = any(isinstance(v, WrongType) for v in kwargs.values())
    plain = {k: v.value if isinstance(v, WrongType) else v for k, v in kwargs.items()}
    try:
        result = t.call(**plain)
    except ACCEPTED as e:
        assert str(e), f"{type(e).__name__} without a message"
        return
    except (TypeError, ValueError) as e:
        lin = isinstance(e, np.linalg.LinAlgError)
        if wrong and not lin:
            return
        raise AssertionError(f"{type(e).__module__}.{type(e).__name__}: {e}") from e
    except BaseException as e:
        if isinstance(e, (KeyboardInterrupt, SystemExit)) and not isinstance(e, Timeout):
            raise
        raise AssertionError(f"{type(e).__module__}.{type(e).__name__}: {e}") from e
    (t.check or all_finite)(result)


class Timeout(BaseException):
    """Raised by the per-example alarm: the call ran too long (or did not poll signals)."""
