"""CBBA phase II: the consensus decision table (Choi, Brunet, How 2009, Table 1), vectorised over tasks.

Receiver i gets from sender k, for every task j, the sender's winner ``z_kj``, bid ``y_kj`` and
timestamp vector ``s_k``. ``m`` and ``n`` are agents other than i and k. ``s_km > s_im`` means
the sender's information about agent m is newer. Actions: update (take the sender's y, z),
reset (y := 0, z := none) or leave. Ties between equal bids go to the lower agent index (no
winner ranks last), so "y_kj > y_ij" below reads "(y_kj, z_kj) beats (y_ij, z_ij)".

Timestamps are vector clocks: ``s_i[m]`` is the newest stamp of agent m's own clock that i has
heard, directly or relayed. For a direct neighbour this is the stamp carried by its message (the
synchronous CBBA's "time of reception"); for others it is the newest among neighbours (eq. 5).
Agents need no synchronised clocks: only stamps of one agent's clock are ever compared.

Equal news (a departure from the published table, rows 9, 11, 12 and 13). The table moves an
entry about a third agent m only on strictly newer news of m (``s_km > s_im``). Once m can no
longer be heard, because it departed or sits in another component after a split, its stamp stops
rising and is soon equal everywhere; two agents whose entries about m differed at that moment
then never reconcile and the run never settles (the line-topology alternation, docs/algorithms.md "Equal news"). So,
when both sides have the same news of m: row 9 yields to m's claim if it beats the receiver's
own, row 11 keeps the higher of two bids of m, row 13 takes m's claim over none, and row 12
updates when the sender's news is at least as new about both m and n and newer about one of
them, or, news equal about both, when its bid beats. Equal news thus resolves by the bid order
(no winner last), the same everywhere, and every component reaches one view.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

NONE = -1


class Action(IntEnum):
    """What the receiver does with its entry for a task."""

    LEAVE = 0
    UPDATE = 1
    RESET = 2


_LEAVE, _UPDATE, _RESET = int(Action.LEAVE), int(Action.UPDATE), int(Action.RESET)
#: Below this many differing tasks the scalar rules beat numpy's per-call overhead.
SCALAR_LIMIT = 24


def decide_one(
    i: int,
    k: int,
    y_ij: float,
    z_ij: int,
    y_kj: float,
    z_kj: int,
    s_i: np.ndarray,
    s_k: np.ndarray,
) -> Action:
    """The table's action for one task, row by row (the reference the vectorised form must match)."""
    big = s_i.shape[0]
    beats = y_kj > y_ij or (y_kj == y_ij and (big if z_kj < 0 else z_kj) < (big if z_ij < 0 else z_ij))
    newer_zk = z_kj >= 0 and s_k[z_kj] > s_i[z_kj]
    newer_zi = z_ij >= 0 and s_k[z_ij] > s_i[z_ij]
    if z_kj == k:
        if z_ij == i:  # row 1
            return Action.UPDATE if beats else Action.LEAVE
        if z_ij == k or z_ij < 0:  # rows 2, 4
            return Action.UPDATE
        return Action.UPDATE if newer_zi or beats else Action.LEAVE  # row 3
    if z_kj == i:
        if z_ij == k:  # row 6
            return Action.RESET
        if z_ij == i or z_ij < 0:  # rows 5, 8
            return Action.LEAVE
        return Action.RESET if newer_zi else Action.LEAVE  # row 7
    if z_kj >= 0:  # the sender thinks m
        return _sender_thinks_m(i, k, z_ij, z_kj, s_i, s_k, beats, newer_zk, newer_zi)
    if z_ij == k:  # row 15
        return Action.UPDATE
    if z_ij == i or z_ij < 0:  # rows 14, 17
        return Action.LEAVE
    return Action.UPDATE if newer_zi else Action.LEAVE  # row 16


def _sender_thinks_m(
    i: int,
    k: int,
    z_ij: int,
    z_kj: int,
    s_i: np.ndarray,
    s_k: np.ndarray,
    beats: bool,
    newer_zk: bool,
    newer_zi: bool,
) -> Action:
    """Rows 9-13 of :func:`decide_one`: the sender k thinks a third agent m wins (``z_kj = m``)."""
    older_zk = s_i[z_kj] > s_k[z_kj]
    same_zk = not newer_zk and not older_zk  # both heard the same of m (see "Equal news" above)
    if z_ij == i:  # row 9
        return Action.UPDATE if (newer_zk or same_zk) and beats else Action.LEAVE
    if z_ij == k:  # row 10
        return Action.UPDATE if newer_zk else Action.RESET
    if z_ij == z_kj:  # row 11
        return Action.UPDATE if newer_zk or (same_zk and beats) else Action.LEAVE
    if z_ij < 0:  # row 13
        return Action.UPDATE if newer_zk or same_zk else Action.LEAVE
    older_zi = s_i[z_ij] > s_k[z_ij]
    if newer_zk and (newer_zi or beats):  # row 12
        return Action.UPDATE
    if not older_zk and not older_zi and (newer_zk or newer_zi or beats):  # row 12, equal news
        return Action.UPDATE
    return Action.RESET if newer_zi and older_zk else Action.LEAVE


def _build_table() -> np.ndarray:
    """Action by (sender case, receiver case, condition bits), from the row-by-row rules.

    Sender cases: 0 k, 1 i, 2 m, 3 none. Receiver cases: 0 i, 1 k, 2 (unused), 3 another agent,
    4 none. Bits: 1 newer_zk, 2 older_zk, 4 newer_zi, 8 beats, 16 z_ij == z_kj (so "another
    agent" is the sender's m rather than an n), 32 older_zi.
    """
    table = np.zeros(4 * 5 * 64, dtype=np.int8)
    i, k, m, n = 0, 1, 2, 3
    for sc, zk in enumerate((k, i, m, NONE)):
        for rc in range(5):
            for bits in range(64):
                zi = (i, k, m, n, NONE)[rc]
                if rc == 3 and bits & 16:
                    zi = zk if zk not in (i, k, NONE) else n
                s_i, s_k = np.zeros(4), np.zeros(4)
                if zk >= 0 and bits & 1:
                    s_k[zk] += 1
                if zk >= 0 and bits & 2:
                    s_i[zk] += 1
                if zi >= 0 and zi != zk and bits & 4:
                    s_k[zi] += 1
                if zi >= 0 and zi != zk and bits & 32:
                    s_i[zi] += 1
                y_k, y_i = (2.0, 1.0) if bits & 8 else (1.0, 2.0)
                table[(sc * 5 + rc) * 64 + bits] = decide_one(i, k, y_i, zi, y_k, zk, s_i, s_k)
    return table


_TABLE = _build_table()


def decide(
    i: int,
    k: int,
    y_i: np.ndarray,
    z_i: np.ndarray,
    s_i: np.ndarray,
    y_k: np.ndarray,
    z_k: np.ndarray,
    s_k: np.ndarray,
) -> np.ndarray:
    """The table's action for every task of receiver i on a message from k (an ``Action`` int8 array).

    Vectorised: each task's case (who each side thinks wins) and the table's conditions (sender
    newer / older about z_kj and about z_ij, bid beats, same winner) index a lookup
    table built from :func:`decide_one`. Per-agent codes are gathered with the winner index;
    index -1 (no winner) lands on the extra last entry, which codes "none".
    """
    n = s_i.shape[0]
    newer = (s_k > s_i).astype(np.int16)
    older = (s_i > s_k).astype(np.int16)
    snd = np.full(n + 1, 2 * 320, dtype=np.int16)
    snd[:n] += newer + 2 * older
    snd[k], snd[i], snd[n] = 0 + newer[k] + 2 * older[k], 320, 3 * 320
    rcv = np.full(n + 1, 3 * 64, dtype=np.int16)
    rcv[:n] += 4 * newer + 32 * older
    rcv[i], rcv[k], rcv[n] = 0, 64, 4 * 64
    beats = y_k > y_i
    tie = y_k == y_i
    if tie.any():
        beats |= tie & (z_k.astype(np.uint32) < z_i.astype(np.uint32))
    idx = snd[z_k] + rcv[z_i]
    idx += beats.view(np.int8) * np.int16(8)
    idx += (z_k == z_i).view(np.int8) * np.int16(16)
    return _TABLE[idx]


def apply_message(
    i: int,
    y: np.ndarray,
    z: np.ndarray,
    s: np.ndarray,
    k: int,
    y_k: np.ndarray,
    z_k: np.ndarray,
    s_k: np.ndarray,
) -> bool:
    """Apply one message from k to receiver i's (y, z, s) in place, then merge the timestamps.

    Only tasks where the two views differ are examined: where y and z agree every rule of the
    table leaves the entry as it is (update copies equal values; no rule resets an equal entry).
    Returns whether any entry changed.
    """
    diff = np.nonzero((z_k != z) | (y_k != y))[0]
    touched = False
    if diff.size > SCALAR_LIMIT:
        act = decide(i, k, y[diff], z[diff], s, y_k[diff], z_k[diff], s_k)
        upd = diff[act == _UPDATE]
        rst = diff[act == _RESET]
        y[upd] = y_k[upd]
        z[upd] = z_k[upd]
        y[rst] = 0.0
        z[rst] = NONE
        touched = bool(upd.size or rst.size)
    elif diff.size:
        for j in diff.tolist():
            a = decide_one(i, k, float(y[j]), int(z[j]), float(y_k[j]), int(z_k[j]), s, s_k)
            if a == _UPDATE:
                y[j], z[j] = y_k[j], z_k[j]
                touched = True
            elif a == _RESET:
                y[j], z[j] = 0.0, NONE
                touched = True
    np.maximum(s, s_k, out=s)
    return touched


def release_outbid(i: int, y: np.ndarray, z: np.ndarray, bundle: list[int]) -> int:
    """Cut the bundle at its first task i no longer wins; reset the later tasks i still holds (eq. 6).

    Returns the index at which the bundle was cut (``len(bundle)`` when nothing was lost). The
    caller truncates the bundle, its bids and its path.
    """
    for n, j in enumerate(bundle):
        if z[j] != i:
            later = np.asarray(bundle[n + 1 :], dtype=np.int64)
            if later.size:
                mine = later[z[later] == i]
                y[mine] = 0.0
                z[mine] = NONE
            return n
    return len(bundle)
