"""The bus room's config: the shipped file is valid; bad values are refused naming the key."""

from __future__ import annotations

import copy

import pytest
import yaml

from forkpilot.bus.config import bus_config, config_from_dict, load_bus_config
from forkpilot.errors import ConfigError


def shipped() -> dict:
    from importlib import resources

    return yaml.safe_load(resources.files("forkpilot.bus").joinpath("bus.yaml").read_text())


def test_shipped_config_loads():
    c = bus_config()
    assert c.zenoh.listen_host == "127.0.0.1"
    assert c.zenoh.reliable and c.zenoh.block_when_congested
    assert c.recorder.compression == "zstd"


@pytest.mark.parametrize(
    "path, value, needle",
    [
        (("recorder", "chunk_size_bytes"), 10, "recorder.chunk_size_bytes"),
        (("recorder", "compression"), "gzip", "recorder.compression"),
        (("replay", "abs_tol"), -1.0, "replay.abs_tol"),
        (("ping", "roundtrip_timeout_s"), 0, "ping.roundtrip_timeout_s"),
    ],
)
def test_bad_values_name_the_key(path, value, needle):
    d = copy.deepcopy(shipped())
    d[path[0]][path[1]] = value
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        config_from_dict(d)


def test_unknown_key_and_missing_file(tmp_path):
    d = copy.deepcopy(shipped())
    d["zenoh"]["multicast"] = True
    with pytest.raises(ConfigError, match="zenoh.multicast"):
        config_from_dict(d)
    with pytest.raises(ConfigError, match="not found"):
        load_bus_config(tmp_path / "none.yaml")
    f = tmp_path / "c.yaml"
    f.write_text(yaml.safe_dump(shipped()))
    assert load_bus_config(f) == bus_config()
