"""The SGA kernel in C (``_sga.c``); ``sga.NativeCall.run`` is its one caller (by name, ``sga.NativeCall``).

Any C-contiguous buffer of the right type and length is taken: float64 for distances, scores
and budgets, int64 for codes, capacities and the outputs, uint8 or bool for ``has_end``.
"""

from numpy import ndarray

def run(
    n: int,
    m: int,
    eps: float,
    codes: ndarray,
    dist_st: ndarray,
    dist_te: ndarray,
    dist_tt: ndarray,
    row0: ndarray,
    gain: ndarray,
    dist_se: ndarray,
    energy: ndarray,
    epd: ndarray,
    capacity: ndarray,
    has_end: ndarray,
    raw: ndarray,
    paths: ndarray,
    plen: ndarray,
    /,
) -> None: ...
