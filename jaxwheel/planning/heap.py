"""The binary min-heap the compiled searches (A*, the approach's Hybrid-A*) share.

A heap is three preallocated arrays of equal length, ``keys`` (float64, e.g. f), ``ties``
(float64, e.g. g) and ``items`` (any integer payload, e.g. a cell), plus its size, which the
caller keeps (every helper returns the new size). Order (:func:`before`): the smaller key first,
equal keys toward the *larger* tie; entries equal in both come out in an unspecified order, so a
search that must be reproducible depends on this exact sift code, which is why there is one
copy. A search without a tie-break passes its keys array as the ties too, and each key as its
own tie: then the order is plain ``key <`` and no second array is read.

The helpers are ``inline="always"`` so every kernel gets them compiled into its own loop (no
call overhead, same machine code as the hand-inlined loops they replace). numba's cache does not
notice edits here: after changing this file, clear the callers' cache (``__pycache__/*.nbi``,
``*.nbc`` in jaxwheel/planning) or they keep running the old code.
"""

from __future__ import annotations

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)


@numba.njit(cache=True, nogil=True, inline="always")
def before(key_a, tie_a, key_b, tie_b):  # pragma: no cover - compiled
    """Heap order: smaller key first, equal keys toward the larger tie."""
    return key_a < key_b or (key_a == key_b and tie_a > tie_b)


@numba.njit(cache=True, nogil=True, inline="always")
def _put(keys, ties, items, i, key, tie, item):  # pragma: no cover - compiled
    keys[i] = key
    ties[i] = tie
    items[i] = item


@numba.njit(cache=True, nogil=True, inline="always")
def heap_push(keys, ties, items, size, key, tie, item):  # pragma: no cover - compiled
    """Add an entry (the arrays must have room for ``size + 1``); returns the new size."""
    i = size
    while i > 0:  # sift up: move parents down while the new entry goes before them
        up = (i - 1) >> 1
        if not before(key, tie, keys[up], ties[up]):
            break
        _put(keys, ties, items, i, keys[up], ties[up], items[up])
        i = up
    _put(keys, ties, items, i, key, tie, item)
    return size + 1


@numba.njit(cache=True, nogil=True, inline="always")
def heap_pop(keys, ties, items, size):  # pragma: no cover - compiled
    """Remove the top entry (``size`` > 0); returns (its key, tie, item, the new size)."""
    key, tie, item = keys[0], ties[0], items[0]
    size -= 1
    if size > 0:
        # Sift the last entry down from the root: move the earlier child up while it goes first.
        key_last, tie_last, item_last = keys[size], ties[size], items[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            right = child + 1
            if right < size and before(keys[right], ties[right], keys[child], ties[child]):
                child = right
            if not before(keys[child], ties[child], key_last, tie_last):
                break
            _put(keys, ties, items, i, keys[child], ties[child], items[child])
            i = child
        _put(keys, ties, items, i, key_last, tie_last, item_last)
    return key, tie, item, size


@numba.njit(cache=True, nogil=True, inline="always")
def heap_grown(keys, ties, items, size):  # pragma: no cover - compiled
    """The heap's arrays copied into ones twice as long (for a heap that is full)."""
    capacity = 2 * keys.shape[0]
    grown_keys = np.empty(capacity, dtype=keys.dtype)
    grown_ties = np.empty(capacity, dtype=ties.dtype)
    grown_items = np.empty(capacity, dtype=items.dtype)
    grown_keys[:size] = keys[:size]
    grown_ties[:size] = ties[:size]
    grown_items[:size] = items[:size]
    return grown_keys, grown_ties, grown_items
