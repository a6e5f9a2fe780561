"""Shared pieces of the property-based reader tests (tests/fuzz/): settings profiles, mutation
strategies and the reader contract.

The contract of every reader a user feeds: a (mutated) file either loads into finite, well-shaped arrays,
or raises the reader's own error type (a ``ValueError`` subclass) whose message names the file. Anything
else (a ``TypeError``, a ``zipfile.BadZipFile``, a bare numpy ``ValueError`` that names no file) fails.

Profiles, chosen with ``DRPOSE_FUZZ`` (``make test`` uses ``ci``, ``make fuzz`` uses ``full``):

- ``ci`` (default): 25 examples per reader, derandomized (the same examples on every run);
- ``full``: 2,000 examples per reader from the seed given by ``--hypothesis-seed`` (``make fuzz`` prints
  it), so a failure is replayed with the same seed or with the printed ``@reproduce_failure`` blob;
- ``census``: as ``full``, but a contract violation is recorded as a hypothesis event (shown by
  ``--hypothesis-show-statistics``) instead of failing, to count the failures of each kind
  (``DRPOSE_FUZZ_TALLY=<file>`` writes one line per example for exact counts).
"""

from __future__ import annotations

import copy
import os
import re
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st

_COMMON = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.filter_too_much])
settings.register_profile("ci", max_examples=25, derandomize=True, **_COMMON)
settings.register_profile("full", max_examples=2000, **_COMMON)
settings.register_profile("census", max_examples=2000, **_COMMON)
PROFILE = os.environ.get("DRPOSE_FUZZ", "ci")
if PROFILE not in ("ci", "full", "census"):
    raise ValueError(f"DRPOSE_FUZZ={PROFILE!r}: expected ci, full or census")
settings.load_profile(PROFILE)

# ----------------------------------------------------------------------------- values that break readers

SPECIAL_FLOATS = (float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 1.7e308, 0.0, -1.0, 1e-320, 2.5)
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.sampled_from(SPECIAL_FLOATS),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
)
# JSON-serialisable junk: scalars, ragged lists, nested dicts.
json_junk = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner, max_size=3)),
    max_leaves=8,
)
_DTYPES = ("float64", "float32", "int64", "int8", "uint8", "bool", "complex64", "U3", "S2")


@st.composite
def arrays(draw: st.DrawFn, like: np.ndarray | None = None) -> np.ndarray:
    """An array of another dtype and/or shape, or ``like`` with a few entries made NaN / inf / huge."""
    if like is not None and like.size and like.dtype.kind in "biuf" and draw(st.booleans()):
        out = np.array(like, dtype=np.float64 if like.dtype.kind not in "fc" else like.dtype)
        flat = out.reshape(-1)
        for _ in range(draw(st.integers(1, 3))):
            flat[draw(st.integers(0, flat.size - 1))] = draw(st.sampled_from(SPECIAL_FLOATS))
        return out
    shape = draw(st.lists(st.integers(0, 4), max_size=4))
    if like is not None and like.ndim and draw(st.booleans()):  # the same shape with one axis changed
        shape = list(like.shape)
        axis = draw(st.integers(0, len(shape) - 1))
        shape[axis] = draw(st.sampled_from([0, 1, max(shape[axis] - 1, 0), shape[axis] + 1, 3]))
    dtype = np.dtype(draw(st.sampled_from(_DTYPES)))
    size = int(np.prod(shape))
    if dtype.kind in "US":
        return np.array(draw(st.lists(st.text("ab1.", max_size=2), min_size=size, max_size=size)),
                        dtype=dtype).reshape(shape)
    values = draw(st.lists(st.sampled_from(SPECIAL_FLOATS[3:]), min_size=size, max_size=size))
    with np.errstate(all="ignore"):
        return np.array(values, dtype=np.float64).astype(dtype).reshape(shape)


def _children(value: Any) -> list[Any]:
    if isinstance(value, dict):
        return list(value)
    if isinstance(value, list):
        return list(range(len(value)))
    return []


def _mutate_node(draw: st.DrawFn, value: Any, junk: st.SearchStrategy, numpy: bool) -> tuple[bool, Any]:
    """(keep?, new value) for one node: replace it, drop it (from its parent), or edit it in place."""
    ops = ["replace", "drop"]
    if isinstance(value, dict):
        ops += ["drop_key", "add_key"]
    if isinstance(value, list):
        ops += ["truncate", "append"]
    if isinstance(value, np.ndarray):
        ops += ["array", "array", "object"]
    op = draw(st.sampled_from(ops))
    if op == "drop":
        return False, None
    if op == "drop_key" and value:
        key = draw(st.sampled_from(sorted(value, key=repr)))
        return True, {k: v for k, v in value.items() if k != key}
    if op == "add_key":
        return True, {**value, draw(st.one_of(st.text(max_size=5), st.sampled_from(["layout", "frame", "id"]))):
                      draw(junk)}
    if op == "truncate":
        return True, value[: draw(st.integers(0, max(len(value) - 1, 0)))]
    if op == "append":
        return True, [*value, draw(junk)]
    if op == "array":
        return True, draw(arrays(like=value))
    if op == "object":  # ragged object array (np.save pickles it)
        return True, np.array([np.zeros(2), np.zeros(3)], dtype=object)
    return True, draw(st.one_of(junk, arrays()) if numpy else junk)


@st.composite
def mutated(draw: st.DrawFn, valid: Any, numpy: bool = False, max_mutations: int = 3) -> Any:
    """A deep copy of the nested dict/list/array ``valid`` with 1..``max_mutations`` random edits, each at a
    node reached by walking down from the root (values replaced by other types / NaN / huge / nested dicts,
    keys or list entries dropped, lists cut, arrays reshaped or retyped)."""
    doc = copy.deepcopy(valid)
    junk = json_junk
    for _ in range(draw(st.integers(1, max_mutations))):
        parent, key, node = None, None, doc
        while _children(node) and draw(st.sampled_from([True, True, True, False])):  # descend (p = 3/4)
            parent, key = node, draw(st.sampled_from(_children(node)))
            node = node[key]
        keep, new = _mutate_node(draw, node, junk, numpy)
        if parent is None:
            doc = new if keep else draw(junk)
        elif keep:
            parent[key] = new
        else:
            del parent[key]
    return doc


@st.composite
def mutated_bytes(draw: st.DrawFn, raw: bytes) -> bytes:
    """``raw`` truncated, with bytes flipped, inserted or deleted (at least one edit)."""
    out = bytearray(raw)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["truncate", "flip", "flip", "insert", "delete"]))
        at = draw(st.integers(0, max(len(out) - 1, 0)))
        if op == "truncate":
            del out[at:]
        elif op == "flip" and out:
            out[at] ^= draw(st.integers(1, 255))
        elif op == "insert":
            out[at:at] = draw(st.binary(min_size=1, max_size=8))
        else:
            del out[at:at + draw(st.integers(1, 64))]
    return bytes(out)


TOKENS = ("nan", "inf", "-inf", "1e999", "-1e999", "1e-400", "0", "-1", "99999999999999999999", "",
          "x", "-", "{", "}", "(", ")", "JOINT", "End", "begin", "end", "root", ":root", "²", "1.5.2", "0x10")


@st.composite
def mutated_text(draw: st.DrawFn, text: str) -> str:
    """Line-level edits of a text file: tokens replaced (numbers by nan/inf/huge/words), lines dropped or
    repeated, the file cut, random characters inserted."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["token", "token", "token", "drop", "repeat", "truncate", "insert"]))
        i = draw(st.integers(0, len(lines) - 1)) if lines else 0
        if not lines:
            lines = [draw(st.text(max_size=20))]
        elif op == "token":
            toks = lines[i].split(" ")
            k = draw(st.integers(0, len(toks) - 1))
            toks[k] = draw(st.one_of(st.sampled_from(TOKENS), st.text(max_size=4)))
            lines[i] = " ".join(toks)
        elif op == "drop":
            del lines[i]
        elif op == "repeat":
            lines.insert(i, lines[i])
        elif op == "truncate":
            lines = lines[:i] + [lines[i][: draw(st.integers(0, len(lines[i])))]]
        else:
            lines.insert(i, draw(st.text(max_size=20)))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the contract


def check_contract(load: Callable[[], Any], named: Path | list[Path], error: type[ValueError],
                   check_loaded: Callable[[Any], None]) -> Any:
    """Run ``load()``: a result must pass ``check_loaded`` (finite, well-shaped); an ``error`` must name one
    of the files ``named``; anything else propagates and fails the test (``census``: counted instead)."""
    files = [named] if isinstance(named, Path) else list(named)
    try:
        try:
            out = load()
        except error as err:
            if not any(str(p) in str(err) for p in files):
                raise AssertionError(f"{type(err).__name__} names no file: {err}") from err
            _record(f"rejected ({type(err).__name__})", str(err))
            return None
        check_loaded(out)
    except Exception as err:
        if PROFILE != "census":
            raise
        _record(f"VIOLATION {_kind(err)}", str(err))
        return None
    _record("loaded")
    return out


def check_file_contract(raw: bytes, name: str, load: Callable[[Path], Any], error: type[ValueError],
                        check_loaded: Callable[[Any], None]) -> Any:
    """``raw`` written as the file ``name`` in a fresh folder, then :func:`check_contract` of ``load(path)``."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(raw)
        return check_contract(lambda: load(path), path, error, check_loaded)


def _record(outcome: str, message: str = "") -> None:
    """A hypothesis event; with ``DRPOSE_FUZZ_TALLY=<file>`` also one line per example (exact counts): test,
    outcome, and the error's message (first 200 characters, on one line)."""
    event(outcome)
    tally = os.environ.get("DRPOSE_FUZZ_TALLY")
    if tally:
        test = os.environ.get("PYTEST_CURRENT_TEST", "?").split(" ")[0]
        with open(tally, "a") as f:
            f.write(f"{test}\t{' '.join(outcome.split())}\t{' '.join(message.split())[:200]}\n")


def _kind(err: BaseException) -> str:
    """``<type> at <function>`` of the innermost drpose frame: one label per kind of failure."""
    cause = err.__cause__ if isinstance(err, AssertionError) and err.__cause__ is not None else err
    frames = [f for f in traceback.extract_tb(cause.__traceback__) if "/drpose/" in f.filename]
    where = f"{Path(frames[-1].filename).name}:{frames[-1].name}" if frames else "the check"
    what = "unnamed " if cause is not err else ""
    detail = f" ({re.sub(r'/[^:]*/', '', str(err))[:60]})" if cause is err and not frames else ""  # no temp path
    return f"{what}{type(cause).__module__}.{type(cause).__name__} at {where}{detail}"


def assert_finite(name: str, value: Any, shape: tuple[int | None, ...] | None = None) -> None:
    """``value`` is a finite numeric array (of ``shape``, ``None`` = any length on that axis)."""
    arr = np.asarray(value)
    assert arr.dtype.kind in "biuf", f"{name}: dtype {arr.dtype}"
    assert np.all(np.isfinite(arr)), f"{name}: non-finite values loaded"
    if shape is not None:
        assert arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape)), (
            f"{name}: shape {arr.shape}, expected {shape}")
