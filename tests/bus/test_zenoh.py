"""Zenoh bus on loopback: two processes, no loss; liveliness; refusals counted; node processes."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import pytest

from forkpilot.bus import codec
from forkpilot.bus import schema as s
from forkpilot.bus.ping import EchoProcess, Pinger
from forkpilot.bus.zenoh_bus import NodeShell, ZenohBus, loopback_endpoint, make_config, topic_key

pytestmark = pytest.mark.zenoh


@pytest.fixture(scope="module")
def echo_pair():
    with EchoProcess(vehicle="t-echo") as echo:
        bus = ZenohBus(echo.vehicle, listen=[], connect=[echo.endpoint])
        try:
            p = Pinger(bus)
            p.wait_ready()
            yield echo, bus, p
        finally:
            bus.close()


@pytest.mark.parametrize("size", [1024, 320 * 240 * 3])
def test_two_processes_exchange_1000_messages_without_loss(echo_pair, size):
    _, _, p = echo_pair
    r = p.burst("ours", 1000, size)
    assert (r["received"], r["lost"], r["corrupt"]) == (1000, 0, 0)
    assert r["in_order"]


def test_bare_path_also_lossless(echo_pair):
    _, _, p = echo_pair
    r = p.burst("bare", 1000, 1024)
    assert (r["received"], r["lost"], r["corrupt"]) == (1000, 0, 0)


def test_roundtrips_measured(echo_pair):
    _, _, p = echo_pair
    r = p.roundtrips("ours", 50, 1024)
    assert r["lost"] == 0 and len(r["rtt_s"]) == 50 and all(x > 0 for x in r["rtt_s"])


def test_liveliness_token_of_the_echo_appears_and_goes():
    with EchoProcess(vehicle="t-live") as echo:
        bus = ZenohBus(echo.vehicle, listen=[], connect=[echo.endpoint])
        try:
            deadline = time.monotonic() + 10
            while "ping_echo" not in bus.alive_nodes(0.5) and time.monotonic() < deadline:
                pass
            assert bus.alive_nodes(0.5) == ["ping_echo"]
            echo.close()
            deadline = time.monotonic() + 10
            while bus.alive_nodes(0.5) and time.monotonic() < deadline:
                pass
            assert bus.alive_nodes(0.5) == []
        finally:
            bus.close()


def test_config_is_peer_loopback_without_multicast():
    ep = loopback_endpoint()
    conf = make_config([ep], ["tcp/127.0.0.1:1"])

    def get(key):
        return json.loads(conf.get_json(key))

    assert get("mode") == "peer"
    assert get("scouting/multicast/enabled") is False
    assert get("listen/endpoints") == [ep] and ep.startswith("tcp/127.0.0.1:")
    assert get("connect/endpoints") == ["tcp/127.0.0.1:1"]
    assert topic_key("demo", "vehicle/odometry") == "forkpilot/demo/vehicle/odometry"


def test_bad_payloads_are_counted_and_dropped():
    ep = loopback_endpoint()
    a = ZenohBus("t-bad", listen=[ep])
    b = ZenohBus("t-bad", listen=[], connect=[ep])
    try:
        got: list[s.Message] = []
        ev = threading.Event()

        def cb(m):
            got.append(m)
            ev.set()

        b.subscribe("system/status", cb)
        key = topic_key("t-bad", "system/status")
        good = s.NodeStatus(t_ns=5, node="n", state="ok", heartbeat=1)
        pub = a.publisher("system/status")
        deadline = time.monotonic() + 10
        while not ev.is_set() and time.monotonic() < deadline:  # until the route is up
            pub.put(good)
            ev.wait(0.1)
        assert got, "no route between the two sessions"
        got.clear()
        ev.clear()
        codec.reset_rejections()
        wrong_version = bytearray(codec.encode(good))
        wrong_version[2] = 99
        for bad in (b"garbage", bytes(wrong_version), codec.encode(s.Clock(t_ns=1)), codec.encode(good)[:-3]):
            a.session.put(key, bad)
        pub.put(good)
        assert ev.wait(5)
        time.sleep(0.2)  # anything still in flight would land now; the counts must not change
        assert got == [good]
        assert b.rejected == 4
        r = codec.rejections()
        assert (r["bad_magic"], r["wrong_version"], r["wrong_type"], r["truncated"]) == (1, 1, 1, 1)
    finally:
        b.close()
        a.close()


def test_node_shell_paced_by_sim_clock_steps_on_schedule():
    from forkpilot.vehicle.nodes import DeadReckoningNode

    ep = loopback_endpoint()
    drv = ZenohBus("t-clock", listen=[ep])
    nb = ZenohBus("t-clock", listen=[], connect=[ep])
    try:
        core = DeadReckoningNode()
        shell = NodeShell(core, nb, pacing="clock")
        odo: list[s.Odometry] = []
        drv.subscribe("vehicle/odometry", odo.append)
        clock = drv.publisher("sim/clock")
        ticks = drv.publisher("sensors/encoders")
        stop = threading.Event()
        th = threading.Thread(target=shell.run, kwargs={"duration_s": 0.05, "stop": stop}, daemon=True)
        th.start()
        assert clock.wait_for_subscribers() and ticks.wait_for_subscribers()
        assert shell._pubs["vehicle/odometry"].wait_for_subscribers()
        for k in range(7):
            t = 1_000_000_000 + k * 10_000_000
            ticks.put(s.EncoderTicks(t_ns=t, drive_count=100 * k, steer_count=0, seq=k))
            # different subscriptions' callbacks are not ordered with each other: let the tick land
            # before the clock that releases the step (a simulator paces itself the same way)
            deadline = time.monotonic() + 10
            while shell.received < k + 1 and time.monotonic() < deadline:
                time.sleep(0.001)
            clock.put(s.Clock(t_ns=t))
            while k < 6 and shell.steps < k + 1 and time.monotonic() < deadline:  # and the step run
                time.sleep(0.001)
        th.join(10)
        stop.set()
        deadline = time.monotonic() + 10  # a loaded machine may take a while to deliver the last ones
        while len(odo) < 6 and time.monotonic() < deadline:
            time.sleep(0.01)
        # steps at the clock's instants 1.00 s .. 1.05 s: six of them, stamped on schedule
        assert [o.t_ns for o in odo] == [1_000_000_000 + k * 10_000_000 for k in range(6)], (odo, shell.steps, shell.received)
        assert shell.steps == 6
        # straight ahead: x grows by 100 counts of wheel per step
        per_step = 100 * core.spec.drive_rad_per_count * core.spec.geometry.wheel_radius_m
        assert [o.pose.x_m for o in odo] == pytest.approx([k * per_step for k in range(6)], rel=1e-9, abs=1e-12)
    finally:
        nb.close()
        drv.close()


@pytest.mark.slow
def test_graph_nodes_as_separate_processes(tmp_path):
    """`forkpilot node` three times: the demo graph's driver, motor control and truck, one process
    each, talk over Zenoh; the truck moves on the driver's script."""
    from forkpilot.bus.logread import iter_raw

    ep = loopback_endpoint()
    log = tmp_path / "truck.mcap"
    base = [sys.executable, "-m", "forkpilot", "node"]
    common = ["--graph", "demo", "--bus", "zenoh", "--json"]

    def start(name, *extra):
        return subprocess.Popen(base + [name, *common, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    driver = start("driver", "--listen", ep, "--duration", "5")
    motor = start("motor_control", "--listen", loopback_endpoint(), "--connect", ep, "--duration", "4")
    truck = start("truck", "--listen", loopback_endpoint(), "--connect", ep, "--duration", "3", "--log", str(log))
    outs = {}
    for name, proc in (("truck", truck), ("motor", motor), ("driver", driver)):
        out, err = proc.communicate(timeout=90)
        assert proc.returncode == 0, f"{name}: {err}"
        outs[name] = json.loads(out)
    assert outs["driver"]["published"] >= 150  # 50 Hz for 5 s, less overruns on a busy machine
    assert outs["motor"]["received"] > 50 and outs["motor"]["rejected"] == 0
    assert outs["truck"]["received"] > 50 and outs["truck"]["rejected"] == 0
    cmds = [r.decode() for r in iter_raw(log, {"vehicle/drive_command"})]
    truth = [r.decode() for r in iter_raw(log, {"sim/truth"})]
    assert cmds and max(c.wheel_radps for c in cmds) > 1.0
    assert truth[-1].pose.x_m > 0.3  # the truck moved forward on the driver's commands


def test_node_process_visible_by_liveliness_and_stops_cleanly_on_sigterm(tmp_path):
    import signal

    ep = loopback_endpoint()
    log = tmp_path / "driver.mcap"
    node = subprocess.Popen([sys.executable, "-m", "forkpilot", "node", "driver", "--graph", "demo", "--listen", ep, "--log", str(log), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        alive = subprocess.run([sys.executable, "-m", "forkpilot", "bus", "alive", "--connect", ep, "--vehicle", "demo", "--wait", "20", "--json"], capture_output=True, text=True, timeout=60)
        assert alive.returncode == 0, alive.stderr
        assert json.loads(alive.stdout)["alive"] == ["driver"]
    finally:
        node.send_signal(signal.SIGTERM)
        out, err = node.communicate(timeout=30)
    assert node.returncode == 0, err
    summary = json.loads(out)
    assert summary["published"] > 0 and summary["errors"] == 0
    from forkpilot.bus.logread import log_info

    info = log_info(log)  # closed properly: complete summary, nothing cut
    assert "forkpilot.read" not in info.metadata
    assert {c.topic: c.count for c in info.channels}["vehicle/actuator_command"] == summary["published"]
