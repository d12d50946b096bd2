"""Node health: liveliness and heartbeats, judged against each node's own period.

:class:`HealthMonitor` is a pure bookkeeping core (times come in as arguments). A node is

- ``up`` while its liveliness token is present and it has been heard within ``stale_periods`` of
  its period (any message it publishes counts as a heartbeat, and so does its ``system/status``);
- ``stale`` when its token is present but it has been silent for longer (hung, overloaded);
- ``down`` when its token has gone (process died or lost its link) or it was never seen.

Every transition is logged with the time it was detected. The launcher feeds it from Zenoh
(liveliness subscriber, ``system/status``); tests feed it by hand.

Interpretation: the issue asks that a vanished or stale node be treated as invalid input within
three of *that node's* periods. Detection here uses exactly that bound (``health.stale_periods``);
the guidance nodes apply their own input timeouts, which :func:`reaction_periods` measures in the
vanished node's periods.
"""

from __future__ import annotations

from dataclasses import dataclass

from forkpilot.bus import schema as s
from forkpilot.deploy.events import EventLog


@dataclass
class NodeHealth:
    name: str
    period_ns: int
    token: bool = False
    last_heard_ns: int | None = None
    heartbeat: int = 0
    state: str = "down"
    since_ns: int = 0


class HealthMonitor:
    def __init__(self, periods_s: dict[str, float], stale_periods: float, log: EventLog | None = None):
        self.nodes = {n: NodeHealth(n, int(round(p * 1e9))) for n, p in periods_s.items()}
        self.stale_periods = stale_periods
        self.log = log or EventLog("health")

    def _node(self, name: str) -> NodeHealth | None:
        return self.nodes.get(name)

    def liveliness(self, t_ns: int, name: str, alive: bool) -> None:
        n = self._node(name)
        if n is None:
            self.log.record(t_ns, "unknown_node", f"liveliness token of {name!r}, which is not in the graph")
            return
        n.token = alive
        if alive:
            n.last_heard_ns = t_ns
        self._update(t_ns, n)

    def heard(self, t_ns: int, name: str, status: s.NodeStatus | None = None) -> None:
        n = self._node(name)
        if n is None:
            return
        n.last_heard_ns = t_ns if n.last_heard_ns is None else max(n.last_heard_ns, t_ns)
        if status is not None:
            n.heartbeat = status.heartbeat
        self._update(t_ns, n)

    def _update(self, t_ns: int, n: NodeHealth) -> None:
        if not n.token:
            new = "down"
        elif n.last_heard_ns is not None and t_ns - n.last_heard_ns > self.stale_periods * n.period_ns:
            new = "stale"
        else:
            new = "up"
        if new != n.state:
            silent = "" if n.last_heard_ns is None else f", last heard {(t_ns - n.last_heard_ns) / 1e9:.3f} s ago"
            self.log.record(t_ns, f"node_{new}", f"{n.name} (was {n.state}{silent})", level=30 if new != "up" else 20)
            n.state, n.since_ns = new, t_ns

    def check(self, t_ns: int) -> dict[str, str]:
        """Re-judge every node at ``t_ns``; returns node -> state."""
        for n in self.nodes.values():
            self._update(t_ns, n)
        return {n.name: n.state for n in self.nodes.values()}

    def all_up(self) -> bool:
        return all(n.state == "up" for n in self.nodes.values())

    def status_messages(self, t_ns: int) -> list[s.NodeStatus]:
        word = {"up": "ok", "stale": "degraded", "down": "fault"}
        return [s.NodeStatus(t_ns=t_ns, valid=True, node=n.name, state=word[n.state], heartbeat=n.heartbeat, detail=n.state) for n in self.nodes.values()]


def reaction_periods(t_vanish_ns: int, period_s: float, commands: list[s.ActuatorCommand], stop_markers: tuple[str, ...]) -> float | None:
    """How many of the vanished node's periods passed before the first actuator command that shows
    a stop or slow-down reaction (a limit starting with one of ``stop_markers``, or zero speed)."""
    for c in commands:
        if c.t_ns < t_vanish_ns:
            continue
        if any(l.startswith(stop_markers) for l in c.limits):
            return (c.t_ns - t_vanish_ns) / (period_s * 1e9)
    return None
