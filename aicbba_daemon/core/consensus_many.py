"""CBBA phase II for many receivers at once: exactly :func:`~.consensus.apply_message`, message by message.

A receiver's messages must be applied in order (each one sees the entries and clocks the previous
ones left), but different receivers do not interact. So the in-process simulator applies, for
every receiver at once, its first message, then its second, and so on: T vectorised steps over
(receivers x tasks) instead of receivers x T steps over tasks. Each step is the per-message rule:
only entries where the message differs from the receiver's view are decided (the table leaves
agreeing entries alone), a message not newer about its sender than the receiver's clock is stale
and skipped, and the clocks merge by element-wise maximum after the decisions. Tasks on which
every message and every receiver already agree are left out of the steps altogether (late in a
run, nearly all of them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from .consensus import _TABLE, _UPDATE, NONE


class Bids(Protocol):
    """What consensus reads from a message: its sender, winning bids, winners and clock vector."""

    @property
    def sender(self) -> int: ...
    @property
    def y(self) -> np.ndarray: ...
    @property
    def z(self) -> np.ndarray: ...
    @property
    def s(self) -> np.ndarray: ...


def apply_inboxes(
    receivers: np.ndarray, y: np.ndarray, z: np.ndarray, s: np.ndarray, inboxes: Sequence[Sequence[Bids]]
) -> tuple[np.ndarray, np.ndarray]:
    """Apply each receiver's inbox in order to its rows of ``y``, ``z`` (R, M) and ``s`` (R, N), in place.

    Row r belongs to agent ``receivers[r]``, whose messages are ``inboxes[r]``. Returns per row
    whether any entry was updated or reset, and how many messages were stale: the same as calling
    :func:`~.consensus.apply_message` on each fresh message of each inbox in turn.
    """
    n_rows = len(inboxes)
    touched = np.zeros(n_rows, dtype=bool)
    stale = np.zeros(n_rows, dtype=np.int64)
    table, slot = _message_table(inboxes)
    if not table:
        return touched, stale
    ks = np.fromiter((m.sender for m in table), dtype=np.intp, count=len(table))
    ys, zs, ss = (np.stack([getattr(m, f) for m in table]) for f in ("y", "z", "s"))
    cols = _contested(y, z, ys, zs)
    yc, zc, ys, zs = (np.take(a, cols, axis=1) for a in (y, z, ys, zs))  # C-ordered, as _apply needs
    for pos in range(slot.shape[1]):
        rows = np.flatnonzero(slot[:, pos] >= 0)
        u = slot[rows, pos]
        k = ks[u]
        fresh = ss[u, k] > s[rows, k]
        if not fresh.all():
            stale[rows[~fresh]] += 1
            rows, u, k = rows[fresh], u[fresh], k[fresh]
        if rows.size:
            touched[rows] |= _apply(receivers[rows], rows, k, yc, zc, s, ys[u], zs[u], ss[u])
    y[:, cols], z[:, cols] = yc, zc
    return touched, stale


def _contested(y: np.ndarray, z: np.ndarray, ys: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """The tasks on which some message or receiver differs from the first message.

    Elsewhere every message equals every receiver's entry, so no message is ever decided there
    (an entry only moves at a message that differs from it): those columns are left out.
    """
    same = (zs == zs[0]).all(axis=0)
    same &= (ys == ys[0]).all(axis=0)
    same &= (z == zs[0]).all(axis=0)
    same &= (y == ys[0]).all(axis=0)
    return np.flatnonzero(~same)


def _message_table(inboxes: Sequence[Sequence[Bids]]) -> tuple[list[Bids], np.ndarray]:
    """The distinct messages (a broadcast reaches many inboxes), and each inbox's as table indices.

    ``slot[r, p]`` is the table index of row r's p-th message, -1 past the end of its inbox.
    """
    seen: dict[int, int] = {}
    order = [seen.setdefault(id(m), len(seen)) for inbox in inboxes for m in inbox]
    table = list({id(m): m for inbox in inboxes for m in inbox}.values())  # first occurrences, in order
    lens = np.fromiter(map(len, inboxes), dtype=np.intp, count=len(inboxes))
    slot = np.full((len(inboxes), int(lens.max(initial=0))), -1, dtype=np.intp)
    slot[np.arange(slot.shape[1]) < lens[:, None]] = order
    return table, slot


def _apply(
    recv: np.ndarray,
    rows: np.ndarray,
    k: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    s: np.ndarray,
    yk: np.ndarray,
    zk: np.ndarray,
    sk: np.ndarray,
) -> np.ndarray:
    """One message per row (``rows`` distinct): decide the differing entries, apply, merge clocks.

    Returns, per row, whether an entry was updated or reset.
    """
    full = rows.size == y.shape[0]  # every receiver: no gather, no scatter of its rows
    yi, zi = (y, z) if full else (y[rows], z[rows])
    snd, rcv = _codes(recv, k, s[rows], sk)
    s[rows] = np.maximum(s[rows], sk)
    diff = zk != zi
    diff |= yk != yi
    flat = np.flatnonzero(diff)
    if not flat.size:
        return np.zeros(rows.size, dtype=bool)
    m = y.shape[1]
    r = flat // m
    zkf, ykf, zif, yif = zk.ravel()[flat], yk.ravel()[flat], zi.ravel()[flat], yi.ravel()[flat]
    base = r * snd.shape[1] + 1  # column z + 1 of row r
    idx = snd.ravel()[base + zkf] + rcv.ravel()[base + zif]
    beats = ykf > yif
    beats |= (ykf == yif) & (zkf.astype(np.uint32) < zif.astype(np.uint32))
    idx += beats.view(np.int8) * np.int16(8)
    idx += (zkf == zif).view(np.int8) * np.int16(16)
    act = _TABLE[idx]
    moves = np.flatnonzero(act)
    out = np.zeros(rows.size, dtype=bool)
    if moves.size:
        upd = act[moves] == _UPDATE
        at_r, at_j = r[moves], flat[moves] - r[moves] * m
        yi[at_r, at_j] = np.where(upd, ykf[moves], 0.0)
        zi[at_r, at_j] = np.where(upd, zkf[moves], NONE)
        out[r[moves]] = True
        if not full:
            y[rows], z[rows] = yi, zi
    return out


#: Code offsets by sign(s_k - s_i) + 1 (older, same, newer): see :func:`~.consensus.decide`.
_SND = np.array([2 * 320 + 2, 2 * 320, 2 * 320 + 1], dtype=np.int16)
_RCV = np.array([3 * 64 + 32, 3 * 64, 3 * 64 + 4], dtype=np.int16)


def _codes(recv: np.ndarray, k: np.ndarray, before: np.ndarray, sk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the table-index codes of every winner index as :func:`~.consensus.decide` builds them.

    Rows are (receiver i, sender k) pairs; column 0 codes "no winner", column a + 1 agent a, so
    a winner index z reads column z + 1.
    """
    t = sk.shape[0]
    cmp = np.sign(sk - before)
    cmp += 1
    seq = np.arange(t)
    snd = np.empty((t, sk.shape[1] + 1), dtype=np.int16)
    snd[:, 0] = 3 * 320
    snd[:, 1:] = _SND[cmp]
    snd[seq, k + 1] -= 2 * 320
    snd[seq, recv + 1] = 320
    rcv = np.empty_like(snd)
    rcv[:, 0] = 4 * 64
    rcv[:, 1:] = _RCV[cmp]
    rcv[seq, recv + 1] = 0
    rcv[seq, k + 1] = 64
    return snd, rcv
