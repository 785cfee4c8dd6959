"""lap_model.memo: results cached on the arrays' contents, handed out read-only."""

import numpy as np
import pytest

from lap_model import memo, surface


def _counted():
    calls = []

    @memo.by_content
    def doubled(values, factor=2.0):
        calls.append(1)
        return values * factor

    return doubled, calls


def test_equal_contents_are_computed_once_and_different_ones_again():
    doubled, calls = _counted()
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    first = doubled(a)
    again = doubled(a.copy())  # another array, the same bytes
    assert len(calls) == 1 and np.array_equal(first, again)
    changed = a.copy()
    changed[0, 0] = 7
    assert doubled(changed)[0, 0] == 14 and len(calls) == 2
    assert doubled(a.astype(np.float64))[0, 1] == 2 and len(calls) == 3  # same values, other dtype
    assert doubled(a.reshape(3, 2)).shape == (3, 2) and len(calls) == 4  # same bytes, other shape


def test_keyword_arguments_are_part_of_the_key():
    doubled, calls = _counted()
    a = np.ones(4, np.float32)
    assert doubled(a, factor=3.0)[0] == 3 and doubled(a)[0] == 2 and doubled(a, factor=3.0)[0] == 3
    assert len(calls) == 2


def test_results_are_read_only_so_no_caller_changes_the_next_ones():
    doubled, _ = _counted()
    out = doubled(np.ones(3, np.float32))
    with pytest.raises(ValueError):
        out[0] = 5
    assert doubled(np.ones(3, np.float32))[0] == 2


def test_the_oldest_entry_is_dropped_past_the_limit():
    doubled, calls = _counted()
    arrays = [np.full(2, i, np.float32) for i in range(memo.ENTRIES + 1)]
    for a in arrays:
        doubled(a)
    doubled(arrays[-1])
    assert len(calls) == memo.ENTRIES + 1  # the newest is still held
    doubled(arrays[0])
    assert len(calls) == memo.ENTRIES + 2  # the oldest was dropped


def test_the_surface_is_the_same_cached_or_not():
    rng = np.random.default_rng(0)
    depth = (1.0 + 0.01 * rng.standard_normal((64, 64))).astype(np.float32)
    face = np.zeros((64, 64), bool)
    face[12:52, 16:48] = True
    cached = surface.surface_depth(depth, face)
    plain = surface.surface_depth.__wrapped__(depth, face)
    assert np.array_equal(cached, plain) and not cached.flags.writeable
    assert surface.face_oval(face) == surface.face_oval.__wrapped__(face)
