"""The zombie classes of the fault campaign: agents whose liveliness vanished come back after a result.

``relay-return``: a third of the agents reach the rest only through a relay router process
(:mod:`.rigs`). Once the swarm agreed and two robots execute a task (one behind the relay, one
not: their ``started`` put on ``progress/<id>`` as a robot's), the relay is SIGKILLed, and a
router is started again on its endpoint :data:`RELAY_BACK_S` later.

``hang-lease``: once the swarm agreed and two robots execute a task (the victim's and another's),
the victim is SIGSTOPped for :data:`HANG_S`, past zenoh's lease (10 s): the router drops its
session meanwhile, and its token vanishes as a killed one's does. Then it is SIGCONTed.

Either way the orchestrator publishes the result without them (they departed and nobody killed
them, so it lingers: ``linger_s``), the agents come back as new incarnations
(docs/protocol.md, rule 8a) and the swarm agrees again. :meth:`Zombies.check_after` then reads the
agents' live state :data:`READ_AFTER_S` after the run, on its own, and compares it with the last
published revision: every agent live on one digest, each holding what the revision says, and
the task of the robot that stayed live still its own (an executing task never moves while its
agent is live).
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from collections.abc import Mapping
from typing import Any

from ..core.cbba import LOCK_BID
from ..core.model import Scenario
from ..daemon.orchestrator import Swarm
from ..daemon.router import start_router_process, stop_process
from ..daemon.watch import RunState
from ..transport.plans import Progress, encode_progress

#: Seconds from the relay's death to a router on its endpoint again.
RELAY_BACK_S = 3.0
#: Seconds the hung agent stays stopped: past zenoh's default lease of 10 s.
HANG_S = 12.0
#: Seconds after the run when the live state is read.
READ_AFTER_S = 2.0
#: How long the orchestrator keeps watching after a result without them (s).
LINGER_S = {"relay-return": RELAY_BACK_S + 15.0, "hang-lease": HANG_S + 15.0}
#: Seconds between two puts of a robot's ``started`` until its lock shows.
REPUT_S = 0.3


class Zombies:
    """The tick hook and the after-check of one zombie run on ``swarm`` (its mission ``scn``).

    ``cls``: ``relay-return`` or ``hang-lease``; ``victims``: the agents behind the relay, or the
    hung one; ``relay``: the relay process and its endpoint, and the router it connects to.
    """

    def __init__(
        self,
        cls: str,
        swarm: Swarm,
        scn: Scenario,
        victims: tuple[str, ...],
        relay: tuple[subprocess.Popen[str], str, str] | None = None,
    ) -> None:
        self.cls, self.swarm, self.scn, self.victims, self.relay = cls, swarm, scn, victims, relay
        self.phase = "agree"  # agree -> start -> fault -> back
        self.executing: dict[str, str] = {}  # agent -> the task its robot executes
        self.last_put = 0.0
        self.t_fault: float | None = None
        self.relay_again: subprocess.Popen[str] | None = None
        self.timer: threading.Timer | None = None
        self.problems: list[str] = []
        self.events: list[tuple[float, str, str]] = []
        self._closed = threading.Event()

    # ------------------------------------------------------------------ during the run
    def __call__(self, run: RunState) -> None:
        now = time.monotonic()
        t = now - run.t_publish
        snap = run.snapshot
        if self.phase in ("agree", "start"):
            run.net_until = max(run.net_until, t + 1.0)  # nothing is final before the fault
        if self.phase == "agree" and snap is not None and snap.converged:
            self._pick(snap.statuses)
            self.phase = "start"
        if self.phase == "start":
            if self._locked(snap.statuses if snap is not None else {}):
                self._fault(run, now)
            elif now - self.last_put >= REPUT_S:
                self._put_started()
                self.last_put = now
        if self.phase == "fault" and self.t_fault is not None:
            mission = self.swarm.monitor.mission
            dead_s = mission.dead_ms / 1000.0 if mission is not None else 1.5
            period_s = mission.period_ms / 1000.0 if mission is not None else 0.1
            run.net_until = max(run.net_until, self.t_fault - run.t_publish + dead_s + 2 * period_s)

    def _pick(self, statuses: Mapping[int, Any]) -> None:
        """The robots that start: the first victim with a task (if one has any), and the first
        other agent with one."""
        ids = self.scn.agent_ids
        paths = {ids[i]: st.path for i, (st, _) in statuses.items()}
        for group in (self.victims, tuple(a for a in ids if a not in self.victims)):
            holder = next((a for a in group if paths.get(a)), None)
            if holder is not None:
                self.executing[holder] = self.scn.tasks[paths[holder][0]].id

    def _put_started(self) -> None:
        mission = self.swarm.monitor.mission
        assert mission is not None and self.swarm.transport is not None
        for aid, task in self.executing.items():
            p = Progress(agent=aid, mission=mission.mission_id, event="started", task=task)
            self.swarm.transport.put(self.swarm.keys.progress(aid), encode_progress(p))

    def _locked(self, statuses: Mapping[int, Any]) -> bool:
        """Whether every agent's status shows each started task locked by its robot's agent."""
        if len(statuses) < self.scn.n_agents:
            return False
        for aid, task in self.executing.items():
            i, j = self.scn.agent_index[aid], self.scn.task_index[task]
            if not all(st.z[j] == i and st.y[j] >= LOCK_BID for st, _ in statuses.values()):
                return False
        return True

    def _fault(self, run: RunState, now: float) -> None:
        self.phase, self.t_fault = "fault", now
        if self.cls == "relay-return":
            assert self.relay is not None
            proc, _, _ = self.relay
            proc.kill()
            proc.wait(timeout=5)
            self._event(run, "kill", "relay-router")
            self.timer = threading.Timer(RELAY_BACK_S, self._relay_back)
        else:
            assert self.swarm.procs is not None
            self.swarm.procs.signal(self.victims[0], signal.SIGSTOP)
            self._event(run, "hang", self.victims[0])
            self.timer = threading.Timer(HANG_S, self._resume)
        self.timer.daemon = True
        self.timer.start()

    def _event(self, run: RunState | None, what: str, who: str) -> None:
        ev = (time.monotonic(), what, who)
        self.events.append(ev)
        if run is not None:
            run.events.append(ev)

    def _relay_back(self) -> None:
        assert self.relay is not None
        _, endpoint, upstream = self.relay
        self._event(None, "restart", "relay-router")
        self.phase = "back"  # its clients may reconnect before it says it listens
        try:
            self.relay_again, _ = start_router_process(self.swarm.keys.swarm, connect=(upstream,), listen=endpoint)
        except (ConnectionError, OSError) as exc:
            self.problems.append(f"relay router: could not start again on {endpoint} ({exc})")
            return
        # the router ends with the thread that started it (its parent-death signal is per thread)
        self._closed.wait()

    def _resume(self) -> None:
        assert self.swarm.procs is not None
        self._event(None, "resume", self.victims[0])
        self.phase = "back"
        self.swarm.procs.signal(self.victims[0], signal.SIGCONT)

    # ------------------------------------------------------------------ after the run
    def check_after(self, result: Mapping[str, Any]) -> list[str]:
        """The live state :data:`READ_AFTER_S` after the run against the last revision (see the
        module doc); the problems found (none: they agree)."""
        out = list(self.problems)
        if self.phase != "back":
            out.append(f"zombies: the run ended in phase '{self.phase}' (they never came back)")
        if not any(a not in self.victims for a in self.executing):
            out.append("zombies: no robot of an agent that stayed live executed a task")
        time.sleep(READ_AFTER_S)
        monitor = self.swarm.monitor
        mission = monitor.mission
        monitor.refresh(max(0.5, 3 * (mission.period_ms if mission is not None else 100) / 1000.0))
        snap = monitor.snapshot()
        ids, tasks = self.scn.agent_ids, self.scn.tasks
        revision = result.get("verdict", {}).get("revision")
        assignment = result.get("assignment", {})
        if snap.live != set(range(len(ids))):
            out.append(
                "after the run: not live: " + ", ".join(ids[i] for i in sorted(set(range(len(ids))) - snap.live))
            )
        digests = {st.digest for st, _ in snap.statuses.values()}
        if len(digests) != 1:
            out.append(f"after the run: {len(digests)} digests among the agents")
        for i, (st, _) in sorted(snap.statuses.items()):
            held = [tasks[j].id for j in st.path]
            if held != list(assignment.get(ids[i], [])):
                out.append(f"after the run: {ids[i]} holds {held}, revision {revision} says {assignment.get(ids[i])}")
        for aid, task in self.executing.items():
            if aid not in self.victims and task not in assignment.get(aid, []):
                out.append(f"executing task {task} of {aid} (live throughout) moved")
        return out

    def close(self) -> None:
        """Stop the timer and the router started again (the rig stops the first relay)."""
        if self.timer is not None:
            self.timer.cancel()
        if self.relay_again is not None:
            stop_process(self.relay_again)
        self._closed.set()
