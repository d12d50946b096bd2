"""A node's event log: what went wrong and how the node reacted, with the time it happened.

Events are kept in memory (for summaries and tests) and sent to :mod:`logging` under
``forkpilot.deploy``, so a launched process writes them to its log too."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

_LOG = logging.getLogger("forkpilot.deploy")
_LOG.addHandler(logging.NullHandler())  # a library logs; the application decides where to


@dataclass(frozen=True)
class Event:
    t_ns: int
    source: str
    kind: str
    detail: str = ""


@dataclass
class EventLog:
    source: str
    events: list[Event] = field(default_factory=list)

    def record(self, t_ns: int, kind: str, detail: str = "", level: int = logging.WARNING) -> Event:
        ev = Event(int(t_ns), self.source, kind, detail)
        self.events.append(ev)
        _LOG.log(level, "%s t=%.3fs %s %s", self.source, t_ns / 1e9, kind, detail)
        return ev

    def kinds(self) -> list[str]:
        return [e.kind for e in self.events]

    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e.kind == kind)
