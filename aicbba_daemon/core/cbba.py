"""One CBBA agent as a pure step: agent state + received messages -> new state + message to send.

The same :class:`CbbaEngine` drives the in-process simulator and the Zenoh daemons. It holds no
clock and does no I/O: the caller passes ``now`` (rounds in the simulator, milliseconds in the
daemons) and carries the messages. The engine keeps a :class:`~.bundle.Planner` as a cache of
the current path's insertion costs; results depend only on the state and the inbox.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .bundle import NONE, BuildStats, Planner, build_bundle, greedy_cut, guarded, win_threshold
from .consensus import apply_message, release_outbid
from .consensus_many import apply_inboxes
from .heuristics import DMG_HEURISTICS, HEURISTICS, check_heuristic
from .model import MAX_REWARD, Problem
from .stamps import saturate

__all__ = ["HEURISTICS", "NONE", "AgentState", "BidMessage", "CbbaEngine", "Heard", "changed", "digest", "step_all"]

#: The claim of an agent on a task its robot executes (plus the second the lock was taken): above
#: any bid a scenario allows, so nobody outbids it (docs/live.md, "Robots execute").
LOCK_BID = 10.0 * MAX_REWARD
#: At or above this a claim marks a task its robot finished: never outbid, never released.
DONE_BID = 100.0 * MAX_REWARD


@dataclass(frozen=True, eq=False)
class BidMessage:
    """What an agent broadcasts: its view of every task's winning bid and winner, and its clock vector."""

    sender: int
    y: np.ndarray  # (M,) float64 winning bids
    z: np.ndarray  # (M,) int32 winners, NONE = -1
    s: np.ndarray  # (N,) int64 newest stamp of each agent's clock known to the sender
    heuristic: str


#: What a rival replay depends on besides the thresholds: the bundle, the kept count, the freed tasks.
RivalKey = tuple[tuple[int, ...], int, bytes | None]


@dataclass(frozen=True, eq=False)
class AgentState:
    """An agent's CBBA state. ``bundle`` is in the order tasks were added, ``path`` in execution order."""

    index: int
    y: np.ndarray
    z: np.ndarray
    s: np.ndarray
    bundle: tuple[int, ...] = ()
    path: tuple[int, ...] = ()
    bids: tuple[float, ...] = ()
    steps: int = 0
    dmg_violations: int = 0
    warped: int = 0
    heuristic_mismatches: int = 0
    stale_messages: int = 0
    needs_build: bool = True  # the view changed outside a step (initial state, a released agent)
    kept: int = 0  # the bundle's first ``kept`` tasks were kept by a replan policy (bundle.greedy_cut)
    guard: np.ndarray | None = None  # tasks held when the live mission began (bundle.guarded)
    freed: np.ndarray | None = None  # executing tasks a departure freed (release_agent): rivals of kept ones


@dataclass(frozen=True, eq=False)
class Heard:
    """An agent's view after consensus on its inbox, before it rebuilds (see :meth:`CbbaEngine.finish`)."""

    y: np.ndarray
    z: np.ndarray
    s: np.ndarray
    touched: bool  # consensus updated or reset an entry
    mismatches: int  # messages of another heuristic
    stale: int  # messages skipped as not newer about their sender
    done: tuple[np.ndarray, np.ndarray] | None = None  # the finished-task claims heard (:func:`done_claims`)


def done_claims(
    msgs: Sequence[BidMessage], carries: dict[int, bool] | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The finished-task claims (``y >= DONE_BID``) that ``msgs`` carry: per task the highest such
    claim and its winner (0 and ``NONE`` where none does); None when no message carries one.
    ``carries``: whether each message (by ``id``) carries one at all, worked out once for a
    round in which many receivers read the same broadcasts (:func:`step_all`)."""
    best: tuple[np.ndarray, np.ndarray] | None = None
    for msg in msgs:
        if carries is not None and not carries.get(id(msg), True):
            continue
        mask = msg.y >= DONE_BID
        if not mask.any():
            continue
        if best is None:
            best = (np.zeros_like(msg.y), np.full_like(msg.z, NONE))
        higher = mask & (msg.y > best[0])
        best[0][higher], best[1][higher] = msg.y[higher], msg.z[higher]
    return best


def digest(state: AgentState | BidMessage) -> str:
    """A short hash of the winners and bids: equal digests mean the agents agree."""
    h = hashlib.blake2b(digest_size=8)
    h.update(np.ascontiguousarray(state.z, dtype=np.int32).tobytes())
    h.update(np.ascontiguousarray(state.y, dtype=np.float64).tobytes())
    return h.hexdigest()


def changed(a: AgentState, b: AgentState) -> bool:
    """Whether the winners, bids or bundle differ between two states."""
    return a.bundle != b.bundle or not np.array_equal(a.z, b.z) or not np.array_equal(a.y, b.y)


class CbbaEngine:
    """CBBA for agent ``index`` of ``problem`` with bidding heuristic ``heuristic`` (H1..H4).

    ``base_path`` holds tasks the agent already does outside the auction (used by ICBA's
    re-auction): they stay in its path, cost energy and capacity, and are never bid on by it.
    ``allowed`` (a boolean mask over tasks) restricts which tasks the agent may bid on.
    ``base_first``: the base path stays at the head of the path (tasks its robot executes,
    ``session/progress.py``): nothing is inserted before them.
    """

    def __init__(
        self,
        problem: Problem,
        index: int,
        heuristic: str,
        *,
        base_path: Sequence[int] = (),
        allowed: np.ndarray | None = None,
        base_first: bool = False,
    ) -> None:
        if not 0 <= index < problem.n_agents:
            raise ValueError(f"index: agent index {index} out of range 0..{problem.n_agents - 1}")
        self.problem = problem
        self.index = index
        self.heuristic = check_heuristic(heuristic)
        self.base_path = tuple(int(j) for j in base_path)
        self._base_set = frozenset(self.base_path)
        self._allowed = allowed
        self._fixed = len(self.base_path) if base_first else 0
        self._planner = Planner(problem, index, allowed, self._fixed)
        self._no_rival: tuple[RivalKey, np.ndarray] | None = None  # see _release_behind_rivals

    def initial_state(self) -> AgentState:
        """No bids, no winners, all clocks at zero."""
        m, n = self.problem.n_tasks, self.problem.n_agents
        return AgentState(
            self.index, np.zeros(m), np.full(m, NONE, dtype=np.int32), np.zeros(n, dtype=np.int64), path=self.base_path
        )

    def message(self, state: AgentState) -> BidMessage:
        """The state as a broadcast message (arrays are shared, never mutated afterwards)."""
        return BidMessage(self.index, state.y, state.z, state.s, self.heuristic)

    def step(
        self,
        state: AgentState,
        inbox: Sequence[BidMessage],
        now: int,
        departed: frozenset[int] = frozenset(),
        locks_kept: frozenset[int] = frozenset(),
    ) -> tuple[AgentState, BidMessage]:
        """Consensus on every inbox message in order, release outbid tasks, rebuild, stamp the clock.

        A message whose sender's own stamp is not newer than what this agent already knows of the
        sender (a duplicate, a reordered or a stale one, or one from before the sender departed)
        is skipped and counted in ``stale_messages``; the decision table makes the rest safe.
        ``departed``: agents this one has released and not heard from since; their messages are
        skipped, and claims of theirs that consensus brought back (relayed by a neighbour that
        heard them later than this agent did) are reset again, so a departed winner never returns;
        those of ``locks_kept`` (departed agents within their takeover delay) keep their locks.
        """
        i = self.index
        heard, mismatches = self.heard(inbox, departed, locks_kept)
        y, z, s = state.y.copy(), state.z.copy(), state.s.copy()
        touched, stale = False, 0
        for msg in heard:
            k = msg.sender
            if msg.s[k] <= s[k]:  # not newer than what we know of k: a duplicate, reordered or from a past life
                stale += 1
                continue
            touched |= apply_message(i, y, z, s, k, msg.y, msg.z, msg.s)
        facts = done_claims([m for m in inbox if m.sender != i])  # from any sender, a departed one too
        view = Heard(y, z, s, touched, mismatches, stale, facts)
        return self.finish(state, view, now, departed, locks_kept)

    def heard(
        self, inbox: Sequence[BidMessage], departed: frozenset[int], locks_kept: frozenset[int] = frozenset()
    ) -> tuple[list[BidMessage], int]:
        """The messages consensus reads (not its own, not from departed agents, same heuristic) and
        how many were of another heuristic. A departed agent within its takeover delay
        (``locks_kept``) is read too: its last bid may carry a lock taken just before it went
        (sent before its token vanished, delivered after), and :meth:`finish` resets its other
        claims while keeping its locks, as it does for the same claims relayed by a neighbour."""
        others = [m for m in inbox if m.sender != self.index and (m.sender not in departed or m.sender in locks_kept)]
        kept = [m for m in others if m.heuristic == self.heuristic]
        return kept, len(others) - len(kept)

    def finish(
        self,
        state: AgentState,
        view: Heard,
        now: int,
        departed: frozenset[int] = frozenset(),
        locks_kept: frozenset[int] = frozenset(),
    ) -> tuple[AgentState, BidMessage]:
        """The rest of :meth:`step` after consensus: mask departed claims, release, rebuild, stamp.

        ``view`` holds the arrays consensus produced (owned by the new state from here on).
        """
        i = self.index
        y, z, s = view.y, view.z, view.s
        touched = keep_done(state, view) or view.touched or state.needs_build
        if departed:
            back = np.isin(z, np.fromiter(departed, dtype=np.int32, count=len(departed))) & (y < DONE_BID)
            if locks_kept:
                waiting = np.fromiter(locks_kept, dtype=np.int32, count=len(locks_kept))
                back &= ~(np.isin(z, waiting) & (y >= LOCK_BID))
            if back.any():
                y[back], z[back] = 0.0, NONE
                touched = True
        stats = BuildStats()
        bundle, bids, path = list(state.bundle), list(state.bids), state.path
        if touched:  # an unchanged view cannot change the bundle: the last build found nothing to win
            cut = release_outbid(i, y, z, bundle)
            if self.heuristic in DMG_HEURISTICS:
                cut = self._release_behind_rivals(y, z, bundle, cut, min(state.kept, cut), state.guard, state.freed)
            elif state.freed is not None:  # other bids: yield to freed executing tasks alone
                cut = self._release_behind_rivals(y, z, bundle, cut, cut, state.guard, state.freed)
            kept = self._base_set.union(bundle[:cut])
            bundle, bids = bundle[:cut], bids[:cut]
            self._planner.set_path([j for j in state.path if j in kept])
            stats = build_bundle(self._planner, self.heuristic, y, z, bundle, bids, state.guard)
            path = tuple(self._planner.path)
        s[i] = saturate(max(int(s[i]) + 1, int(now)))  # never past the wire's range (docs/protocol.md)
        new = AgentState(
            i,
            y,
            z,
            s,
            tuple(bundle),
            path,
            tuple(bids),
            state.steps + 1,
            state.dmg_violations + stats.dmg_violations,
            state.warped + stats.warped,
            state.heuristic_mismatches + view.mismatches,
            state.stale_messages + view.stale,
            False,
            min(state.kept, len(bundle)),
            state.guard,
            state.freed,
        )
        return new, self.message(new)

    def _release_behind_rivals(
        self,
        y: np.ndarray,
        z: np.ndarray,
        bundle: list[int],
        cut: int,
        kept: int = 0,
        guard: np.ndarray | None = None,
        freed: np.ndarray | None = None,
    ) -> int:
        """Release the bundle from the first position where a now-winnable task beats the one taken.

        With DMG scores the bundle should be the greedy sequence given the others' bids; a task
        that was held elsewhere when the agent moved on, and is free now, would otherwise stay out
        of reach behind cheaper ones, and the run could settle away from the sequential greedy
        assignment (Theorem 1). The released tasks are this agent's own, reset like outbid ones.

        The replay depends on the bundle and on each task's win threshold only, and a rival needs
        a threshold below its score: when the same bundle found no rival before and no threshold
        fell since, it finds none now, and the replay is skipped. The first ``kept`` tasks (kept by
        a live mission's replan policy, docs/live.md) yield to no rival but a task of ``freed``
        (a departed robot was executing it), and ``guard`` raises the others' tasks' thresholds as the bundle
        build does.
        """
        held = tuple(bundle[:cut])
        threshold = guarded(win_threshold(self.index, y, z, self.problem.n_agents), self.index, z, guard)
        threshold[list(held)] = np.inf  # the bundle's own tasks are not rivals
        key = (held, kept, None if freed is None else freed.tobytes())
        last = self._no_rival
        if last is not None and last[0] == key and bool(np.all(threshold >= last[1])):
            return cut  # the same bundle found no rival, and no task got easier to win since
        replay = Planner(self.problem, self.index, self._allowed, self._fixed)
        replay.set_path(list(self.base_path))
        n = greedy_cut(replay, self.heuristic, y, z, list(held), threshold, kept, freed=freed)
        self._no_rival = (key, threshold) if n == cut else None
        later = np.asarray(bundle[n:cut], dtype=np.int64)
        y[later], z[later] = 0.0, NONE
        return n

    def release_agent(self, state: AgentState, k: int, keep_locks: bool = False) -> AgentState:
        """Agent k departed: reset the tasks it held and tombstone its clock entry.

        The tombstone lives in k's own clock domain: ``s[k]`` becomes the newest stamp of k heard
        so far plus one, so no message of k's previous life that this agent has heard (or an
        older one) is adopted again, while a rejoining k is heard at its first message, whatever
        the offset between its clock and this agent's (no releaser wall clock is involved). Newer
        claims of k relayed by others are masked by :meth:`step`'s ``departed`` while k stays
        departed. The freed tasks are re-auctioned at the next :meth:`step`; its robot's executing
        ones (claims of ``LOCK_BID`` and more) against the tasks a replan policy kept too
        (``AgentState.freed``, :func:`~.bundle.greedy_cut`). ``keep_locks``: those stay k's, for
        its takeover delay.
        """
        y, z, s = state.y.copy(), state.z.copy(), state.s.copy()
        gone = (z == k) & (y < (LOCK_BID if keep_locks else DONE_BID))  # a finished task stays finished
        executing = gone & (y >= LOCK_BID)  # its robot's executing tasks: owed to the mission
        y[gone] = 0.0
        z[gone] = NONE
        s[k] = saturate(int(s[k]) + 1)
        freed = state.freed
        if executing.any():
            freed = executing if freed is None else freed | executing
        return replace(state, y=y, z=z, s=s, needs_build=True, freed=freed)

    def release_own(self, state: AgentState) -> AgentState:
        """This agent learns it was released by the others (it was stalled, hung or cut off longer
        than their heartbeat timeout): drop its whole bundle, reset its own claims, rebuild at the
        next :meth:`step` from the current view, with newer stamps than any claim of before."""
        y, z = state.y.copy(), state.z.copy()
        mine = (z == self.index) & (y < DONE_BID)
        y[mine] = 0.0
        z[mine] = NONE
        return replace(state, y=y, z=z, bundle=(), path=self.base_path, bids=(), needs_build=True)


def keep_done(state: AgentState, view: Heard) -> bool:
    """Finished tasks are facts: a claim of ``DONE_BID`` or more only ever rises (the table may
    not lower one: a restarted agent's fresh bid on a task its earlier life finished must not
    undo the finish), and one heard from any sender is taken (so such an agent learns it finished
    the task; from a departed sender's last bid too: a robot that finished a task just before its
    agent left). Among two, the higher claim wins everywhere. Whether an entry changed."""
    y, z = view.y, view.z
    lowered = (state.y >= DONE_BID) & (y < state.y)
    changed = bool(lowered.any())
    if changed:
        y[lowered], z[lowered] = state.y[lowered], state.z[lowered]
    if view.done is not None:
        higher = (view.done[0] >= DONE_BID) & (view.done[0] > y)
        if higher.any():
            y[higher], z[higher] = view.done[0][higher], view.done[1][higher]
            changed = True
    return changed


def step_all(
    engines: Sequence[CbbaEngine],
    states: Sequence[AgentState],
    inboxes: Sequence[Sequence[BidMessage]],
    nows: Sequence[int],
    departed: Sequence[frozenset[int]],
    locks_kept: Sequence[frozenset[int]] | None = None,
) -> list[tuple[AgentState, BidMessage]]:
    """``[engines[r].step(states[r], inboxes[r], nows[r], departed[r]) for r ...]``, with the consensus
    of all of them vectorised across agents (:func:`~.consensus_many.apply_inboxes`); the results are equal."""
    kept = locks_kept or [frozenset()] * len(engines)
    heard = [e.heard(box, d, k) for e, box, d, k in zip(engines, inboxes, departed, kept)]
    y = np.stack([st.y for st in states])
    z = np.stack([st.z for st in states])
    s = np.stack([st.s for st in states])
    who = np.fromiter((e.index for e in engines), dtype=np.intp, count=len(engines))
    boxes = [[m for m in box if m.sender != e.index] for e, box in zip(engines, inboxes)]  # facts: any sender
    sent = {id(m): m for box in boxes for m in box}  # each broadcast once, however many read it
    carries = {k: bool(np.max(m.y, initial=0.0) >= DONE_BID) for k, m in sent.items()}
    done = [done_claims(box, carries) for box in boxes] if any(carries.values()) else [None] * len(boxes)
    touched, stale = apply_inboxes(who, y, z, s, [h[0] for h in heard])
    return [
        e.finish(
            st,
            Heard(y[r], z[r], s[r], bool(touched[r]), heard[r][1], int(stale[r]), done[r]),
            nows[r],
            departed[r],
            kept[r],
        )
        for r, (e, st) in enumerate(zip(engines, states))
    ]
