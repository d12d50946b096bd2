"""Health of the inputs a guidance core relies on: an input that stops arriving slows the truck
within a few of its own periods, before the longer timeouts stop it (issue 9, "Health").

Interpretation: "treat a node that disappears or goes stale as invalid input and stop or slow the
truck within three of that node's periods". A message older than ``n`` periods of its topic (the
registry's rate, the node's published period) counts as late: from the first step that sees it
late, the speed the core allows ramps down from the speed at that moment at the vehicle's normal
(service) deceleration, v_cap(t) = max(0, v₀ − a·(t − t₀)), and the reason is reported. A fresh
message lifts the cap (recovery); the cores' own longer timeouts still stop the truck outright.
A topic is watched only once it has arrived: before that the core has nothing to follow anyway
(missing inputs are the cores' own "missing" cases).
"""

from __future__ import annotations

import math

from forkpilot.bus.registry import topic as registry_topic


def period_s(topic: str) -> float:
    """The topic's period from the registry's rate [s]."""
    return 1.0 / registry_topic(topic).rate_hz


class LateInputs:
    """Late-input watch over some topics: ``after_periods`` {topic: n}; ``decel_mps2`` the ramp."""

    def __init__(self, after_periods: dict[str, float], decel_mps2: float):
        self.after_ns = {t: int(round(n * period_s(t) * 1e9)) for t, n in after_periods.items()}
        self.decel = float(decel_mps2)
        self._onset: dict[str, tuple[int, float]] = {}

    def check(self, t_ns: int, inputs, speed_mps: float) -> tuple[float, list[tuple[str, float]]]:
        """(speed cap [m/s], [(late topic, its age [s])]); the cap is inf when nothing is late."""
        cap = math.inf
        late = []
        for topic, after in self.after_ns.items():
            msg = inputs.get(topic)
            if msg is None:
                continue
            age = t_ns - msg.t_ns
            if age > after:
                t0, v0 = self._onset.setdefault(topic, (t_ns, abs(speed_mps)))
                cap = min(cap, max(0.0, v0 - self.decel * (t_ns - t0) * 1e-9))
                late.append((topic, age * 1e-9))
            else:
                self._onset.pop(topic, None)
        return cap, late
