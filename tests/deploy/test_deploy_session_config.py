"""A full Zenoh session config from a file: checked for the locked-down properties, each problem
naming its key; the deploy bus opens a session from it."""

from __future__ import annotations

import json
import os

import pytest

from forkpilot.deploy.acl import check_session_config, load_session_config, make_bundle, openssl_available
from forkpilot.errors import ConfigError, InputError

PRODUCERS = {"vehicle/actuator_command": ["central_unit"], "sensors/camera": ["sim"]}


def _configs(tmp_path, mode="usrpwd"):
    from forkpilot.bus.zenoh_bus import free_port

    bundle = make_bundle(tmp_path / mode, "fp", PRODUCERS, mode=mode)
    endpoint = f"{bundle.scheme}/127.0.0.1:{free_port()}"
    return bundle, bundle.write_configs(["central_unit", "sim"], {"central_unit": [endpoint]}, {"sim": [endpoint]})


def _rewrite(path, edit):
    conf = json.loads(path.read_text())
    edit(conf)
    path.write_text(json.dumps(conf))


def test_generated_configs_are_locked_down(tmp_path):
    _, paths = _configs(tmp_path)
    for p in paths:
        rep = check_session_config(p)
        assert rep["locked_down"], rep["problems"]
        assert rep["auth"] == "usrpwd" and rep["user"] == p.stem and rep["acl_rules"] >= 2
    load_session_config(paths[0])  # accepted


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda c: c["scouting"]["multicast"].update(enabled=True), "scouting/multicast/enabled"),
        (lambda c: c["scouting"].pop("gossip"), "scouting/gossip/enabled"),  # zenoh's default is on
        (lambda c: c["access_control"].update(enabled=False), "access_control/enabled"),
        (lambda c: c["access_control"].update(rules=[]), "access_control/rules"),
        (lambda c: c.pop("transport"), "transport: no authentication"),
        (lambda c: c["transport"]["auth"]["usrpwd"].update(dictionary_file="/nonexistent/users.txt"), "transport/auth/usrpwd/dictionary_file"),
    ],
)
def test_each_weakness_is_named_by_its_key(tmp_path, edit, key):
    _, paths = _configs(tmp_path)
    _rewrite(paths[0], edit)
    rep = check_session_config(paths[0])
    assert not rep["locked_down"] and any(p.startswith(key) for p in rep["problems"]), rep["problems"]
    with pytest.raises(ConfigError, match=key.split(":")[0]):
        load_session_config(paths[0])
    load_session_config(paths[0], require_locked=False)  # a user may still open it knowingly


def test_a_dictionary_readable_by_others_is_refused(tmp_path):
    bundle, paths = _configs(tmp_path)
    os.chmod(bundle.directory / "users.txt", 0o644)
    rep = check_session_config(paths[0])
    assert any("readable by others (mode 644" in p for p in rep["problems"])


def test_unreadable_files_are_user_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        check_session_config(tmp_path / "nope.json5")
    bad = tmp_path / "bad.json5"
    bad.write_text("{mode: 'peer', listen: ")
    with pytest.raises(ConfigError, match="not a valid zenoh config"):
        check_session_config(bad)


@pytest.mark.skipif(not openssl_available(), reason="TLS certificates are made with the openssl command line, which is not installed")
def test_mutual_tls_configs_and_their_weaknesses(tmp_path):
    bundle, paths = _configs(tmp_path, "tls")
    rep = check_session_config(paths[0])
    assert rep["locked_down"] and rep["auth"] == "mtls", rep["problems"]
    os.chmod(bundle.directory / "central_unit.key", 0o640)
    _rewrite(paths[1], lambda c: c["transport"]["link"]["tls"].update(enable_mtls=False))
    assert any("listen_private_key" in p and "readable by others" in p for p in check_session_config(paths[0])["problems"])
    assert any(p.startswith("transport/link/tls/enable_mtls") for p in check_session_config(paths[1])["problems"])


def test_security_check_command(tmp_path):
    import subprocess
    import sys

    _, paths = _configs(tmp_path)
    r = subprocess.run([sys.executable, "-m", "forkpilot", "security", "check", str(paths[0]), "--json"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and json.loads(r.stdout)["locked_down"]
    _rewrite(paths[0], lambda c: c["scouting"]["multicast"].update(enabled=True))
    r = subprocess.run([sys.executable, "-m", "forkpilot", "security", "check", str(paths[0])], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "scouting/multicast/enabled" in r.stdout


@pytest.mark.zenoh
def test_the_deploy_bus_opens_a_session_from_a_checked_file(tmp_path):
    from forkpilot.deploy.worker import ConfiguredZenohBus

    _, paths = _configs(tmp_path)
    conf = json.loads(paths[0].read_text())
    conf["connect"]["endpoints"] = []
    paths[0].write_text(json.dumps(conf))
    bus = ConfiguredZenohBus.from_file("fp", paths[0])
    try:
        assert bus.listen == conf["listen"]["endpoints"] and len(bus.listen) == 1 and bus.session is not None
    finally:
        bus.close()
    _rewrite(paths[1], lambda c: c["access_control"].update(enabled=False))
    with pytest.raises(ConfigError, match="access_control/enabled"):
        ConfiguredZenohBus.from_file("fp", paths[1])
