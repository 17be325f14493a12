"""numba's njit when numba is importable, else the plain Python function (same results, slower).

The kernels stay readable Python; compiled they cost about a microsecond per call, which is what
keeps a single-point contact step far below the MBS step (see benchmarks/).
"""
try:
    from numba import njit as _numba_njit

    def njit(function):
        return _numba_njit(cache=True, fastmath=False)(function)
except ImportError:  # pragma: no cover - numba is a declared dependency
    def njit(function):
        return function
