"""The hardware graph end to end, in one process: a video file stands in for the camera and
simulated CiA 402 drives on python-can's virtual bus for the truck."""

from __future__ import annotations

import uuid

import cv2
import numpy as np
import pytest
import yaml

from deploy_simdrive import SimDrive
from forkpilot.bus.graph import build_nodes, graph_from_text
from forkpilot.bus.local import LocalBus
from forkpilot.bus.node import NodeCore
from forkpilot.deploy.config import default_config

CFG = default_config().canopen


class DrivesNode(NodeCore):
    """Steps the simulated drives right after the master, every SYNC period."""

    name = "drives"
    period_s = CFG.sync_period_s
    inputs: dict = {}
    outputs = ()

    def __init__(self, drives):
        self.drives = drives

    def update(self, t_ns, inputs):
        for d in self.drives:
            d.step(t_ns)
        return {}


@pytest.fixture
def campus_video(tmp_path):
    from forkpilot.deploy.bench import _frames

    path = tmp_path / "campus.avi"
    frames = _frames(30)
    h, w = frames[0].image.shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 10.0, (w, h))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write FFV1 video")
    for f in frames:
        writer.write(np.ascontiguousarray(f.image.to_numpy()[..., ::-1]))
    writer.release()
    return path


def test_camera_and_can_drives_replace_the_simulator(campus_video):
    from importlib import resources

    pytest.importorskip("forkpilot.vision.node")
    pytest.importorskip("forkpilot.guidance.central")
    channel = f"fp-hw-{uuid.uuid4().hex}"
    data = yaml.safe_load(resources.files("forkpilot.deploy.graphs").joinpath("truck_hardware.yaml").read_text())
    by_name = {n["name"]: n for n in data["nodes"]}
    by_name["camera_driver"]["params"] = {"video": str(campus_video)}
    by_name["can_drive"]["params"] = {"interface": "virtual", "channel": channel}
    nodes = build_nodes(graph_from_text(yaml.safe_dump(data), "hardware graph on a video and virtual CAN"))
    drives = [
        SimDrive(channel, CFG.traction_node_id, velocity_mode=True, master_id=CFG.master_node_id),
        SimDrive(channel, CFG.steering_node_id, velocity_mode=False, master_id=CFG.master_node_id, max_rate_count_s=2000.0),
    ]
    i = next(k for k, n in enumerate(nodes) if n.name == "can_drive")
    nodes.insert(i + 1, DrivesNode(drives))
    seen: dict[str, list] = {}
    bus = LocalBus(nodes, observers=[lambda tp, m, t: seen.setdefault(tp, []).append(m)])
    try:
        bus.run(2_900_000_000)  # the 30-frame video lasts 3 s
        can_node = next(n for n in nodes if n.name == "can_drive")
        assert can_node.master.drive_ok(bus.now_ns, "traction")[0] and can_node.master.drive_ok(bus.now_ns, "steering")[0]
        cmds = seen["vehicle/actuator_command"]
        assert any(c.source.startswith("vision/proposal") for c in cmds)  # the road seen in the video steers
        assert drives[0].velocity > 0  # the traction drive turns the wheel
        odo = seen["vehicle/odometry"][-1]
        assert odo.valid and odo.distance_m > 0.1  # dead reckoning integrates the drives' encoders
        assert can_node.gate.refused_total == 0
        # the end of the video: invalid frames, the vision proposal goes invalid, the truck stops
        bus.run(6_000_000_000)
        assert not seen["sensors/camera"][-1].valid
        assert abs(drives[0].velocity) < 1.0
    finally:
        for d in drives:
            d.close()
        can_node = next(n for n in nodes if n.name == "can_drive")
        can_node.bus.shutdown()


def test_shipped_deploy_graphs_agree_with_the_registry():
    from importlib import resources

    from forkpilot.bus.graph import check_graph, load_graph

    for name in ("drive_loop.yaml", "truck_hardware.yaml"):
        path = resources.files("forkpilot.deploy.graphs").joinpath(name)
        # structure only: building the hardware graph's drivers would open a camera and a CAN bus
        report = check_graph(load_graph(str(path)), instantiate=False)
        assert report.ok, (name, report.problems)
