"""Locked-down bus: ACL generation, and real Zenoh sessions on loopback where forbidden puts are not delivered."""

from __future__ import annotations

import threading
import time

import pytest

from forkpilot.bus.zenoh_bus import free_port
from forkpilot.deploy.acl import acl_block, alive_key, make_bundle, openssl_available, topic_key
from forkpilot.errors import ConfigError

VEHICLE = "acltest"
PRODUCERS = {
    "vehicle/actuator_command": ["central_unit"],
    "sensors/camera": ["sim"],
    "sensors/encoders": ["sim"],
    "vision/proposal": ["vision"],
    "vehicle/drive_command": ["motor_control"],
}
PRINCIPALS = ["central_unit", "sim", "vision", "motor_control", "recorder"]


def _policy_subjects(acl: dict, topic: str) -> set[str]:
    rid = f"put:{topic}"
    return {s for p in acl["policies"] if rid in p["rules"] for s in p["subjects"]}


def test_only_producers_may_put_their_topics():
    acl = acl_block(VEHICLE, PRODUCERS, PRINCIPALS)
    everyone = set(PRINCIPALS)
    assert _policy_subjects(acl, "vehicle/actuator_command") == everyone - {"central_unit"}
    assert _policy_subjects(acl, "sensors/camera") == everyone - {"sim"}
    rule = next(r for r in acl["rules"] if r["id"] == "put:vehicle/actuator_command")
    assert rule["permission"] == "deny" and rule["flows"] == ["ingress"] and set(rule["messages"]) == {"put", "delete"}
    assert rule["key_exprs"] == [topic_key(VEHICLE, "vehicle/actuator_command")]
    # every subject a policy names is defined, and it is matched by its own name
    defined = {s["id"]: s["usernames"] for s in acl["subjects"]}
    assert all(sub in defined for p in acl["policies"] for sub in p["subjects"])
    assert all(defined[k] == [k] for k in defined)


def test_acl_refuses_unknown_producers_and_topics():
    with pytest.raises(ConfigError, match="not among the principals"):
        acl_block(VEHICLE, {"vehicle/actuator_command": ["ghost"]}, ["central_unit"])
    with pytest.raises(ConfigError, match="unknown topic"):
        acl_block(VEHICLE, {"vehicle/teleport": ["central_unit"]}, ["central_unit"])


class Receiver:
    """A locked-down process that records what reaches it."""

    def __init__(self, bundle, name, endpoint):
        import zenoh

        self.session = zenoh.open(bundle.zenoh_config(name, listen=[endpoint], connect=[]))
        self.got: list[tuple[str, bytes]] = []
        self.lock = threading.Lock()
        self.sub = self.session.declare_subscriber(f"forkpilot/{VEHICLE}/**", self._on)

    def _on(self, sample):
        with self.lock:
            self.got.append((str(sample.key_expr), sample.payload.to_bytes()))

    def wait_for(self, key: str, payload: bytes, timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if (key, payload) in self.got:
                    return True
            time.sleep(0.02)
        return False

    def keys(self, key: str) -> list[bytes]:
        with self.lock:
            return [p for k, p in self.got if k == key]


def _connect(bundle, name, endpoint):
    import zenoh

    return zenoh.open(bundle.zenoh_config(name, listen=[], connect=[endpoint]))


def _put_until_marker(session, rx, forbidden: list[tuple[str, bytes]], marker: tuple[str, bytes]) -> bool:
    """Put the forbidden samples then a permitted marker, repeatedly, until the marker arrives. The
    link is reliable and ordered, so when the marker has arrived so would have the puts before it."""
    for _ in range(50):
        for key, payload in forbidden:
            session.put(key, payload)
        session.put(*marker)
        if rx.wait_for(*marker, timeout_s=0.2):
            return True
    return False


def _check_lockdown(bundle, scheme):
    endpoint = f"{scheme}/127.0.0.1:{free_port()}"
    rx = Receiver(bundle, "motor_control", endpoint)
    sessions = []
    try:
        vision = _connect(bundle, "vision", endpoint)
        central = _connect(bundle, "central_unit", endpoint)
        sim = _connect(bundle, "sim", endpoint)
        sessions = [vision, central, sim]
        act, cam, prop = (topic_key(VEHICLE, t) for t in ("vehicle/actuator_command", "sensors/camera", "vision/proposal"))
        # a compromised vision process forges a command and a camera frame
        assert _put_until_marker(vision, rx, [(act, b"forged-command"), (cam, b"forged-frame")], (prop, b"vision-ok"))
        # the rightful producers get through
        assert _put_until_marker(central, rx, [], (act, b"central-command"))
        assert _put_until_marker(sim, rx, [], (cam, b"sim-frame"))
        assert b"forged-command" not in rx.keys(act)
        assert b"forged-frame" not in rx.keys(cam)
        assert rx.keys(act) and set(rx.keys(act)) == {b"central-command"}
        # a forged liveliness token for the central unit is not seen; the real one is
        forged_token = vision.liveliness().declare_token(alive_key(VEHICLE, "central_unit"))  # kept alive by the reference
        deadline = time.monotonic() + 1.0
        seen_forged = False
        while time.monotonic() < deadline and not seen_forged:
            seen_forged = any(r.ok is not None for r in rx.session.liveliness().get(alive_key(VEHICLE, "central_unit"), timeout=0.2))
        assert not seen_forged
        real_token = central.liveliness().declare_token(alive_key(VEHICLE, "central_unit"))
        deadline = time.monotonic() + 10.0
        seen_real = False
        while time.monotonic() < deadline and not seen_real:
            seen_real = any(r.ok is not None for r in rx.session.liveliness().get(alive_key(VEHICLE, "central_unit"), timeout=0.2))
        assert seen_real
        forged_token.undeclare()
        real_token.undeclare()
    finally:
        for s in sessions:
            s.close()
        rx.session.close()


@pytest.mark.zenoh
def test_forbidden_puts_are_not_delivered_with_user_password_auth(tmp_path):
    bundle = make_bundle(tmp_path / "sec", VEHICLE, PRODUCERS, extra=["recorder"], mode="usrpwd")
    assert (tmp_path / "sec" / "users.txt").stat().st_mode & 0o077 == 0
    _check_lockdown(bundle, "tcp")


@pytest.mark.zenoh
def test_a_process_with_a_wrong_password_gets_no_link(tmp_path):
    import zenoh

    bundle = make_bundle(tmp_path / "sec", VEHICLE, PRODUCERS, mode="usrpwd")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rx = Receiver(bundle, "motor_control", endpoint)
    conf = bundle.session_config("central_unit", listen=[], connect=[endpoint])
    conf["transport"]["auth"]["usrpwd"]["password"] = "guessed"
    rogue = None
    try:
        try:
            rogue = zenoh.open(zenoh.Config.from_json5(__import__("json").dumps(conf)))
        except zenoh.ZError:
            return  # refused at open: nothing can be sent
        key = topic_key(VEHICLE, "vehicle/actuator_command")
        for _ in range(20):
            rogue.put(key, b"impostor")
            time.sleep(0.05)
        assert not rx.wait_for(key, b"impostor", timeout_s=0.5)
    finally:
        if rogue is not None:
            rogue.close()
        rx.session.close()


@pytest.mark.zenoh
@pytest.mark.skipif(not openssl_available(), reason="TLS certificates are made with the openssl command line, which is not installed")
def test_forbidden_puts_are_not_delivered_over_mutual_tls(tmp_path):
    bundle = make_bundle(tmp_path / "tls", VEHICLE, PRODUCERS, extra=["recorder"], mode="tls")
    assert not (tmp_path / "tls" / "ca.key").exists()  # no process can mint identities
    assert bundle.acl["subjects"][0].keys() == {"id", "cert_common_names"}
    _check_lockdown(bundle, "tls")


@pytest.mark.zenoh
def test_router_star_blocks_forged_puts_between_user_password_clients(tmp_path):
    """The topology forkpilot launch uses with usrpwd: every process a client of the router, which
    authenticates each of them and filters their puts."""
    import zenoh

    bundle = make_bundle(tmp_path / "sec", VEHICLE, PRODUCERS, extra=["launcher"], mode="usrpwd")
    hub = f"tcp/127.0.0.1:{free_port()}"

    def open_as(name, router=False):
        conf = bundle.session_config(name, listen=[hub] if router else [], connect=[] if router else [hub])
        conf["mode"] = "router" if router else "client"
        return zenoh.open(zenoh.Config.from_json5(__import__("json").dumps(conf)))

    router = open_as("launcher", router=True)
    motor, vision, central = open_as("motor_control"), open_as("vision"), open_as("central_unit")
    got: list[bytes] = []
    act, prop = topic_key(VEHICLE, "vehicle/actuator_command"), topic_key(VEHICLE, "vision/proposal")
    markers: list[bytes] = []
    lock = threading.Lock()

    def on(sample):
        with lock:
            (markers if str(sample.key_expr) == prop else got).append(sample.payload.to_bytes())

    sub = motor.declare_subscriber(f"forkpilot/{VEHICLE}/**", on)
    try:
        ok = False
        for _ in range(50):
            vision.put(act, b"forged")
            vision.put(prop, b"marker")
            central.put(act, b"legit")
            time.sleep(0.1)
            with lock:
                if markers and b"legit" in got:
                    ok = True
                    break
        assert ok, "the permitted traffic never arrived"
        with lock:
            assert set(got) == {b"legit"}
    finally:
        sub.undeclare()
        for s_ in (motor, vision, central, router):
            s_.close()


@pytest.mark.zenoh
@pytest.mark.skipif(not openssl_available(), reason="TLS certificates are made with the openssl command line, which is not installed")
def test_mutual_tls_blocks_forged_puts_whichever_side_opened_the_link(tmp_path):
    """With user/password only the side that opens a link is authenticated; with mutual TLS both
    are, so a receiver that itself connected to the rogue process still knows who it is."""
    import zenoh

    bundle = make_bundle(tmp_path / "tls", VEHICLE, PRODUCERS, mode="tls")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    rogue = zenoh.open(bundle.zenoh_config("vision", listen=[endpoint], connect=[]))
    motor = zenoh.open(bundle.zenoh_config("motor_control", listen=[], connect=[endpoint]))  # the receiver dials
    got: list[bytes] = []
    act, prop = topic_key(VEHICLE, "vehicle/actuator_command"), topic_key(VEHICLE, "vision/proposal")
    sub = motor.declare_subscriber(f"forkpilot/{VEHICLE}/**", lambda s_: got.append(s_.payload.to_bytes()))
    try:
        for _ in range(50):
            rogue.put(act, b"forged")
            rogue.put(prop, b"marker")
            time.sleep(0.1)
            if b"marker" in got:
                break
        assert b"marker" in got and b"forged" not in got
    finally:
        sub.undeclare()
        motor.close()
        rogue.close()
