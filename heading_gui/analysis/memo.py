"""What a run's analysis computes that the norms and the decision settings do not change, kept
between analyses (issue 26, item 8).

A change of σ_max, σ_ref,max, known σ_ref, M, P, the latitude, the models or the decision rule
re-evaluates criteria (5)/(6) and the risk only: the preprocessing (steps 1-3, the pairing's
subset), ν̂ and the autocorrelation of the differences, the diagnostics of step 9 and the Monte
Carlo replicas of the operating characteristic are the same for the same samples prepared the
same way. They are kept here, keyed by the identity of the run's sample arrays (the entry holds
those arrays, so an id is never reused while its entry lives) and by the settings ``prepare``
reads (trim, drift removal, unit, variant, the excluded intervals).

Everything derived from a prepared run is keyed by its difference array ``x`` (the prepared run's
own, held by the entry). Entries are dropped, oldest first, beyond MAX_SAMPLES prepared samples in
all: the memo never holds much more than the trial on screen. Arrays are treated as immutable, as
everywhere in the analysis (a Run is frozen and the loaders never change a run's samples after
it is made); ``clear()`` forgets everything.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import replace
from typing import Any

import numpy as np

#: The prepared samples the memo keeps at most, over all its entries (a 12 h run at 100 Hz has
#: 4.3 M): a few such trials.
MAX_SAMPLES = 20_000_000


class _Entry:
    """One prepared run and what has been derived from its differences so far."""

    __slots__ = ("derived", "pinned", "prep")

    def __init__(self, prep: Any, pinned: tuple[Any, ...]) -> None:
        self.prep = prep
        self.pinned = pinned  # the input arrays whose ids are in the key: alive while the entry is
        self.derived: dict[Hashable, Any] = {}


_lock = threading.Lock()
_entries: OrderedDict[Hashable, _Entry] = OrderedDict()
_by_x: dict[int, _Entry] = {}
#: id of a value ``derived`` computed -> the entry that holds it (``by_object`` keeps what is
#: derived from that value in the same entry, so it goes with it)
_owner: dict[int, _Entry] = {}
_enabled = True


def clear() -> None:
    """Forget every entry."""
    with _lock:
        _entries.clear()
        _by_x.clear()
        _owner.clear()


def set_enabled(on: bool) -> bool:
    """Turn the memo on or off (off: every analysis computes everything, as benchmarks compare);
    returns the previous state. Turning it off clears it."""
    global _enabled
    with _lock:
        was, _enabled = _enabled, bool(on)
    if not on:
        clear()
    return was


def stats() -> dict[str, int]:
    """How many entries and prepared samples the memo holds (for tests and benchmarks)."""
    with _lock:
        return {"entries": len(_entries), "samples": sum(int(e.prep.n) for e in _entries.values())}


def _forget(entry: _Entry) -> None:
    _by_x.pop(id(entry.prep.series.x), None)
    for v in entry.derived.values():
        if _owner.get(id(v)) is entry:
            del _owner[id(v)]


def prepare_key(run: Any, settings: Any) -> tuple[Any, ...]:
    """Everything ``method.prepare`` reads: the run's arrays (by identity), its excluded intervals
    and time origin, and the settings of steps 1-3. The name is not in it: a renamed run is the
    same data (the result takes the name of the run asked for)."""
    pairing = run.pairing
    arrays = (run.t, run.ts, run.rs)
    if pairing is not None:
        arrays += tuple(a for a in pairing.arrays() if a is not None)
    return (
        tuple(id(a) for a in arrays),
        None if pairing is None else (pairing.method, pairing.epochs, pairing.other),
        run.excluded,
        run.t_epoch0,
        float(settings.trim_start),
        settings.detrend,
        settings.units,
        settings.variant,
    )


def prepared(run: Any, settings: Any, compute: Callable[[Any, Any], Any]) -> Any:
    """``compute(run, settings)`` (method.prepare), or the prepared run kept from an earlier call
    with the same samples and preprocessing, as a Prepared of this very run (its name, source)."""
    if not _enabled:
        return compute(run, settings)
    key = prepare_key(run, settings)
    with _lock:
        entry = _entries.get(key)
        if entry is not None:
            _entries.move_to_end(key)
    if entry is not None:
        # the deviations x − mean serve one criterion (6) only (made absolute in place)
        return replace(entry.prep, run=run, deviations=None)
    prep = compute(run, settings)
    pinned = (run.t, run.ts, run.rs, run.pairing)
    with _lock:
        new = _Entry(prep, pinned)
        old = _entries.pop(key, None)
        if old is not None:
            _forget(old)
        _entries[key] = new
        _by_x[id(prep.series.x)] = new
        total = sum(int(e.prep.n) for e in _entries.values())
        while total > MAX_SAMPLES and len(_entries) > 1:
            _, gone = _entries.popitem(last=False)
            _forget(gone)
            total -= int(gone.prep.n)
    return prep


def derived(x: np.ndarray, what: Hashable, compute: Callable[[], Any]) -> Any:
    """``compute()``, kept under ``what`` for the prepared differences ``x`` (the array of a
    prepared run the memo holds; for any other array it is computed every time)."""
    with _lock:
        entry = _by_x.get(id(x)) if _enabled else None
        if entry is not None and entry.prep.series.x is not x:
            entry = None
        if entry is not None and what in entry.derived:
            return entry.derived[what]
    value = compute()
    if entry is not None:
        with _lock:
            entry.derived[what] = value
            _owner[id(value)] = entry
    return value


def holds(x: np.ndarray) -> bool:
    """x is the differences of a prepared run the memo holds (what is derived from it is kept)."""
    with _lock:
        entry = _by_x.get(id(x)) if _enabled else None
        return entry is not None and entry.prep.series.x is x


def known(x: np.ndarray, what: Hashable) -> Any:
    """What ``derived`` kept under ``what`` for x, or None."""
    with _lock:
        entry = _by_x.get(id(x)) if _enabled else None
        if entry is None or entry.prep.series.x is not x:
            return None
        return entry.derived.get(what)


def remember(x: np.ndarray, what: Hashable, value: Any) -> None:
    """Keep value under ``what`` for x, when x is a prepared run the memo holds."""
    with _lock:
        entry = _by_x.get(id(x)) if _enabled else None
        if entry is not None and entry.prep.series.x is x:
            entry.derived[what] = value
            _owner[id(value)] = entry


def by_object(obj: Any, what: Hashable, compute: Callable[[], Any]) -> Any:
    """``compute()``, kept under ``what`` beside ``obj`` when obj is a value ``derived`` computed
    (e.g. a run's ν̂ and autocorrelation, for the operating characteristic's replicas); for any
    other object it is computed every time."""
    with _lock:
        entry = _owner.get(id(obj)) if _enabled else None
        key = ("of", id(obj), what)
        if entry is not None and not any(v is obj for v in entry.derived.values()):
            entry = None
        if entry is not None and key in entry.derived:
            return entry.derived[key]
    value = compute()
    if entry is not None:
        with _lock:
            entry.derived[key] = value
    return value


__all__ = [
    "MAX_SAMPLES",
    "by_object",
    "clear",
    "derived",
    "holds",
    "known",
    "prepare_key",
    "prepared",
    "remember",
    "set_enabled",
    "stats",
]
