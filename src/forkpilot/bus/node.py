"""The node API: a pure core plus a thin shell.

A core is a class with declared inputs and outputs and ``update(t_ns, inputs) -> outputs``. It never
reads a clock, a file or the bus, so the same core runs on the local bus (simulated time), on Zenoh
(one process per node) and in replay.

Inputs are declared per topic with a delivery mode:

- ``"latest"`` (state variables: odometry, verge): ``inputs[topic]`` is the newest message received,
  or ``None`` if none has arrived yet;
- ``"queue"`` (every message matters: encoder ticks, sonar sweeps): ``inputs[topic]`` is the list of
  messages received since the previous update, oldest first.

``update`` returns ``{topic: message}`` or ``{topic: [messages]}`` for the topics it publishes now
(``None`` or a missing key: nothing this step).

Optional declarations: ``offset_ns`` (phase of the schedule, set by a graph's ``offset_s``);
``input_types`` / ``output_types`` ({topic: message class}) which ``forkpilot graph check`` holds
against the registry. The shells that run a core: :class:`forkpilot.bus.local.LocalBus` (simulated
time), :class:`forkpilot.bus.zenoh_bus.NodeShell` (one process per node) and
:func:`forkpilot.bus.replay.replay` (recorded inputs).
"""

from __future__ import annotations

from typing import ClassVar, Literal, Mapping

from forkpilot.bus.schema import Message

Mode = Literal["latest", "queue"]
Inputs = Mapping[str, "Message | list[Message] | None"]
Outputs = dict[str, "Message | list[Message]"]


class NodeCore:
    """Base class of every node core. Subclasses set ``name``, ``period_s``, ``inputs``, ``outputs``
    (class attributes or in ``__init__``) and implement :meth:`update`."""

    name: ClassVar[str] = "node"
    period_s: float = 0.1
    inputs: Mapping[str, Mode] = {}
    outputs: tuple[str, ...] = ()
    offset_ns: int = 0
    input_types: Mapping[str, type] = {}
    output_types: Mapping[str, type] = {}

    def update(self, t_ns: int, inputs: Inputs) -> Outputs:  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def period_ns(self) -> int:
        return int(round(self.period_s * 1e9))
