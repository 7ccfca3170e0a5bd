"""A robot's view of its agent daemon: the plan (the latest one and each new revision) and the
robot's progress: ``started``, ``done``, ``failed`` and ``report`` (docs/live.md).

A :class:`Robot` opens its own Zenoh session (a client of the swarm's router, or ``config``: the
identity files ``aicbba deploy init`` wrote for the agent), subscribes to ``plan/<agent>`` and asks
the agent's queryable for the current plan, so a robot that starts after its agent still gets the
plan at once. Plans are decoded and checked (``transport/plans.py``); a malformed one is counted
in :attr:`Robot.refused` and never returned.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from types import TracebackType

from ..transport.keys import SwarmKeys
from ..transport.memory import Transport
from ..transport.plans import Plan, Progress, decode_plan, encode_progress
from ..transport.wirebase import WireError

#: How long opening a robot waits for the agent's queryable to answer with its current plan.
FETCH_S = 1.0
#: A progress message not yet confirmed by a plan is put again this often.
RESEND_S = 0.5


class StartsOnHold(RuntimeError):
    """The agent's plan says ``hold``: an agent of the mission is silent and may be cut off, not
    gone, so no robot starts a new task until the plan's hold clears (docs/live.md, "Starts on
    hold"). Wait for the next plan (:meth:`Robot.plans`) and try again."""


def _state(plan: Plan, task: str) -> str | None:
    """The state of ``task`` in ``plan`` (None: not in it)."""
    return next((t.state for t in plan.tasks if t.id == task), None)


class Robot:
    """Agent ``agent``'s robot in swarm ``swarm``; use as a context manager (closes its session).

    ``connect``: the router's endpoint(s) (``tcp/127.0.0.1:7447``); ``config``: a Zenoh JSON5
    config file (TLS identities); ``transport``: an open transport to use instead (not closed).
    """

    def __init__(
        self,
        agent: str,
        *,
        swarm: str = "default",
        config: str | None = None,
        connect: str | Sequence[str] = (),
        transport: Transport | None = None,
    ) -> None:
        self.agent, self.keys = agent, SwarmKeys(swarm)
        self._cond = threading.Condition()
        self._latest: Plan | None = None
        self.refused = 0
        self._owned = transport is None
        if transport is None:
            from ..transport.zenoh_transport import ZenohOptions, ZenohTransport

            endpoints = (connect,) if isinstance(connect, str) else tuple(connect)
            opts = ZenohOptions(mode="client", connect=endpoints, config=config, no_multicast_scouting=True)
            transport = ZenohTransport.open(opts)
        self.transport = transport
        transport.subscribe(self.keys.plan(agent), lambda key, payload: self._offer(payload))
        for payload in transport.fetch(self.keys.plan(agent), FETCH_S):
            self._offer(payload)

    def _offer(self, payload: bytes) -> None:
        try:
            plan = decode_plan(payload, agent=self.agent)
        except WireError:
            self.refused += 1
            return
        with self._cond:
            if self._latest is None or plan.revision > self._latest.revision:
                self._latest = plan
                self._cond.notify_all()

    def plan(self, timeout: float = 5.0) -> Plan:
        """The latest plan; waits up to ``timeout`` s for a first one (TimeoutError if none came)."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._latest is not None, timeout):
                raise TimeoutError(f"no plan of agent '{self.agent}' within {timeout:g} s")
            assert self._latest is not None
            return self._latest

    def plans(self, timeout: float | None = None) -> Iterator[Plan]:
        """Each new revision of the plan as it arrives, starting with the latest one; ends after
        ``timeout`` s without a new revision (None: never). Revisions that arrived while the
        caller was busy are skipped: the iterator always gives the newest."""
        last = 0
        while True:
            deadline = None if timeout is None else time.monotonic() + timeout
            with self._cond:
                while self._latest is None or self._latest.revision <= last:
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        return
                    self._cond.wait(left)
                plan = self._latest
            last = plan.revision
            yield plan

    def started(self, task: str, timeout: float = 5.0) -> Plan:
        """Tell the agent its robot started ``task`` (in its latest plan): the task is locked to this
        robot until it fails it or its agent is gone past the takeover delay. Returns the first plan
        that shows it ``executing``; TimeoutError when none came (the agent refused or is away);
        :class:`StartsOnHold` when the latest plan says ``hold`` (the agent refuses it too)."""
        return self._progress("started", task, "", timeout, lambda p: _state(p, task) == "executing")

    def done(self, task: str, timeout: float = 5.0) -> Plan:
        """Tell the agent its robot finished ``task`` (executing): it leaves the plan's tasks for its
        ``done`` list, its reward is banked, and it is never auctioned again in this mission.
        Returns the first plan that lists it done; TimeoutError when none came."""
        return self._progress("done", task, "", timeout, lambda p: task in p.done)

    def failed(self, task: str, reason: str = "", timeout: float = 5.0) -> Plan:
        """Tell the agent its robot failed ``task``: it goes to the others and never back to this
        robot in this mission. Returns the first plan without it; TimeoutError when none came."""
        return self._progress("failed", task, reason, timeout, lambda p: _state(p, task) is None)

    def report(self, position: Sequence[float], energy: float | None = None, timeout: float = 5.0) -> Plan:
        """Tell the agent where its robot is and how much ``energy`` it has left (None: the agent's
        budget in the mission). The agent plans from there: its done tasks cost nothing more, and
        the path is cut at the first task that no longer fits (an auctioned task after the cut goes
        to the others, an executing one is failed). Returns the first plan that carries the
        report; TimeoutError when none came; ValueError on a position that is not 1..3 finite
        numbers or an energy below 0."""
        pos = tuple(float(x) for x in position)
        if not 1 <= len(pos) <= 3 or not all(math.isfinite(x) for x in pos):
            raise ValueError(f"position: must be 1..3 finite numbers, got {list(position)!r}")
        if energy is not None and not (math.isfinite(energy) and energy >= 0):
            raise ValueError(f"energy: must be a finite number >= 0 or None, got {energy!r}")
        left = None if energy is None else float(energy)
        plan = self.plan(timeout)
        msg = Progress(agent=self.agent, mission=plan.mission, event="report", position=pos, energy=left)

        def carried(p: Plan) -> bool:
            return p.at == pos and (left is None or p.energy == left)

        return self._send(encode_progress(msg), "report", timeout, carried)

    def _progress(self, event: str, task: str, reason: str, timeout: float, done: Callable[[Plan], bool]) -> Plan:
        plan = self.plan(timeout)
        if _state(plan, task) is None and event != "failed" and task not in plan.done:
            raise ValueError(f"task: '{task}' is not in the plan of agent '{self.agent}' (revision {plan.revision})")
        if event == "started" and plan.hold and _state(plan, task) != "executing":
            raise StartsOnHold(
                f"agent '{self.agent}' holds starts (plan revision {plan.revision}): an agent of the mission is"
                " silent; start no new task until the plan's hold clears"
            )
        msg = encode_progress(Progress(agent=self.agent, mission=plan.mission, event=event, task=task, reason=reason))
        return self._send(msg, f"{event} {task}", timeout, done)

    def _send(self, msg: bytes, what: str, timeout: float, done: Callable[[Plan], bool]) -> Plan:
        """Put ``msg`` on the progress key until a plan satisfies ``done`` (put again every
        :data:`RESEND_S`: a put before the agent's subscription reached this session is lost)."""
        deadline = time.monotonic() + timeout
        self.transport.put(self.keys.progress(self.agent), msg)
        next_put = time.monotonic() + RESEND_S
        with self._cond:
            while self._latest is None or not done(self._latest):
                now = time.monotonic()
                if now >= deadline:
                    raise TimeoutError(f"agent '{self.agent}' did not confirm {what} within {timeout:g} s")
                if now >= next_put:  # a put before the agent's subscription reached us is lost: again
                    self.transport.put(self.keys.progress(self.agent), msg)
                    next_put = now + RESEND_S
                self._cond.wait(min(deadline, next_put) - now)
            return self._latest

    def close(self) -> None:
        """Close the session this robot opened."""
        if self._owned:
            self.transport.close()

    def __enter__(self) -> Robot:
        return self

    def __exit__(self, typ: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
