"""Memoise pure functions of numpy arrays on the arrays' contents.

One reconstruction asks for the same surface more than once: the photo texture and the mesh both
fill and destripe the same depth, and every photo of every person shares one face prior, whose oval
and region maps are the same each time.  :func:`by_content` keys a small cache on the bytes of the
array arguments (the bytes themselves, not a digest, so two different arrays never collide) and hands
out read-only results, so that no caller can change what the next one receives.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict

import numpy as np

ENTRIES = 4  # the repeats within one reconstruction and the prior; bounded, as a 2048 px map is 16 MB


def _key_part(value):
    if isinstance(value, np.ndarray):
        return ("array", value.shape, value.dtype.str, value.tobytes())
    return value


def _read_only(value):
    if isinstance(value, np.ndarray):
        value = value.view()
        value.flags.writeable = False
        return value
    if isinstance(value, tuple):
        return tuple(_read_only(v) for v in value)
    return value


def by_content(function):
    """``function`` with its results cached on its arguments' contents (arrays by their bytes, other
    arguments as they are, so they must be hashable); array results come back read-only."""
    store: OrderedDict = OrderedDict()
    lock = threading.Lock()  # inference runs on a worker thread beside the Blender UI

    @functools.wraps(function)
    def cached(*args, **kwargs):
        key = (tuple(_key_part(a) for a in args), tuple((k, _key_part(v)) for k, v in sorted(kwargs.items())))
        with lock:
            if key in store:
                store.move_to_end(key)
                return store[key]
        value = _read_only(function(*args, **kwargs))
        with lock:
            store[key] = value
            while len(store) > ENTRIES:
                store.popitem(last=False)
        return value

    return cached
