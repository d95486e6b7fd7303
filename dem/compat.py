"""The Numba version-specific calls of dem, in one place.

Only one is used: the direct compiled entry of a dispatcher for given arguments
(`compiled_entry`), which skips the dispatcher's typing of every argument on every call.  It
relies on Dispatcher.typeof_pyval and Dispatcher.get_overload, internals of the Numba 0.5x
series this project is tested with; on other versions `compiled_entry` returns the dispatcher
itself (correct, only slower per call).
"""
import numba
import numpy as np

NUMBA_VERSION = tuple(int(p) for p in numba.__version__.split(".")[:2])
HAS_DIRECT_ENTRY = (0, 50) <= NUMBA_VERSION < (0, 60)

_ENTRIES = {}      # (dispatcher, the arguments' _type_key) -> compiled entry


def _type_key(args):
    """What Numba's typeof sees of each argument: array dtype, rank, layout, writeability and
    alignment; the Python type of anything else (tuples recursively)."""
    out = []
    for a in args:
        if isinstance(a, tuple):
            out.append(_type_key(a))
        elif isinstance(a, np.ndarray):
            f = a.flags
            out.append((a.dtype, a.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned))
        else:
            out.append(type(a))
    return tuple(out)


def compiled_entry(dispatcher, head, args):
    """The compiled entry of `dispatcher` for arguments of the Numba types `head` (a tuple of
    Numba types for the leading scalar arguments, always the same for a dispatcher) followed by
    those of the objects `args`, or the dispatcher itself if it has none yet (or on a Numba version without these internals).

    The dispatcher types every argument on every call; a caller that keeps the same argument
    objects can skip that, as the types of given objects do not change.  Resolving new types
    takes about 0.5 ms, a known key a few us."""
    if not HAS_DIRECT_ENTRY:
        return dispatcher
    try:
        key = (dispatcher, _type_key(args))
        fn = _ENTRIES.get(key)
        if fn is None:
            fn = dispatcher.get_overload(head + tuple(dispatcher.typeof_pyval(a) for a in args))
            _ENTRIES[key] = fn
        return fn
    except (KeyError, AttributeError, TypeError, ValueError):
        return dispatcher
