"""Node classes used by the bus tests."""

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore


class WrongTypeNode(NodeCore):
    """Declares that it handles Clock on vehicle/odometry, which the registry types as Odometry."""

    inputs = {"vehicle/odometry": "latest"}
    input_types = {"vehicle/odometry": s.Clock}

    def update(self, t_ns, inputs):
        return {}


from forkpilot.vehicle.nodes import DeadReckoningNode


class NudgedDeadReckoning(DeadReckoningNode):
    """Dead reckoning whose x output is off by ``nudge_m``: a stand-in for a small regression."""

    def __init__(self, nudge_m: float = 1e-7, **kw):
        super().__init__(**kw)
        self.nudge_m = nudge_m

    def update(self, t_ns, inputs):
        out = super().update(t_ns, inputs)
        o = out["vehicle/odometry"]
        import msgspec

        return {"vehicle/odometry": msgspec.structs.replace(o, pose=s.Pose2D(o.pose.x_m + self.nudge_m, o.pose.y_m, o.pose.theta_rad))}


class StatusTally(NodeCore):
    """Reads system/status as a queue and reports what it saw as a WheelState: steer_rad = number
    of messages, wheel_radps = sum of their heartbeats (so replay can check what it was fed)."""

    inputs = {"system/status": "queue"}
    outputs = ("vehicle/wheel_state",)

    def __init__(self, period_s: float = 0.01):
        self.period_s = period_s

    def update(self, t_ns, inputs):
        seen = inputs["system/status"]
        return {"vehicle/wheel_state": s.WheelState(t_ns=t_ns, steer_rad=float(len(seen)), wheel_radps=float(sum(m.heartbeat for m in seen)))}


class RaisingTally(StatusTally):
    """A StatusTally that raises at its fourth step: a regression replay must report, not crash on."""

    def __init__(self, period_s: float = 0.01):
        super().__init__(period_s)
        self.k = 0

    def update(self, t_ns, inputs):
        self.k += 1
        if self.k == 4:
            raise ZeroDivisionError("bad step")
        return super().update(t_ns, inputs)


class TickingClock(NodeCore):
    """Publishes sim/clock (never logged) and a status (logged) every step."""

    outputs = ("sim/clock", "system/status")

    def __init__(self, period_s: float = 0.01):
        self.period_s = period_s
        self.k = 0

    def update(self, t_ns, inputs):
        self.k += 1
        return {"sim/clock": s.Clock(t_ns=t_ns), "system/status": s.NodeStatus(t_ns=t_ns, node="clk", state="ok", heartbeat=self.k)}
