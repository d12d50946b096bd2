"""Round trips and bursts over Zenoh, through our path and through bare Zenoh, for comparison.

- **ours**: the sender encodes a :class:`~forkpilot.bus.schema.BusProbe` with the codec and puts it
  on ``bus/ping`` through :class:`~forkpilot.bus.zenoh_bus.ZenohBus`; the echo decodes it (type and
  version checked), re-encodes it and puts it on ``bus/pong``; the sender decodes the echo.
- **bare**: the same sizes as raw bytes on ``forkpilot/<vehicle>/_bare/ping|pong`` with plain
  ``session.put`` / ``declare_subscriber``; the echo copies the bytes out and puts them back.

Both use reliable, blocking publishers, so a missing echo is a real loss.

``python -m forkpilot.bus.ping --listen ENDPOINT`` runs the echo as its own process (what
``forkpilot bus ping`` and the tests start); it prints ``ready`` once its subscriptions are up.
"""

from __future__ import annotations

import argparse
import struct
import subprocess
import sys
import threading
import time

from forkpilot.bus.config import bus_config
from forkpilot.bus.schema import BusProbe
from forkpilot.bus.zenoh_bus import PREFIX, ZenohBus, loopback_endpoint, tune_malloc_for_large_messages
from forkpilot.errors import ConfigError

MODES = ("ours", "bare")


def _bare_key(vehicle: str, leg: str) -> str:
    return f"{PREFIX}/{vehicle}/_bare/{leg}"


class Echo:
    """Answers both modes on one bus (in this process or in a child)."""

    def __init__(self, bus: ZenohBus) -> None:
        self.bus = bus
        self.count = 0
        pong = bus.publisher("bus/pong")

        def on_ping(msg: BusProbe) -> None:
            self.count += 1
            pong.put(msg)

        bus.subscribe("bus/ping", on_ping)
        s = bus.session
        bare_pub = s.declare_publisher(_bare_key(bus.vehicle, "pong"), **bus.publisher_qos())

        def on_bare(sample) -> None:
            self.count += 1
            bare_pub.put(sample.payload.to_bytes())

        bus._keep.append(bare_pub)
        bus._keep.append(s.declare_subscriber(_bare_key(bus.vehicle, "ping"), on_bare))
        bus.token("ping_echo")


class Pinger:
    """The sending side. ``roundtrips`` measures one message at a time; ``burst`` sends ``count``
    messages back to back and waits for every echo."""

    def __init__(self, bus: ZenohBus) -> None:
        self.bus = bus
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._got: dict[int, int] = {}  # seq -> receive time [ns]
        self._bad = 0
        self._ping = bus.publisher("bus/ping")
        bus.subscribe("bus/pong", self._on_pong)
        s = bus.session
        self._bare_pub = s.declare_publisher(_bare_key(bus.vehicle, "ping"), **bus.publisher_qos())
        bus._keep.append(self._bare_pub)
        bus._keep.append(s.declare_subscriber(_bare_key(bus.vehicle, "pong"), self._on_bare))
        self._payloads: dict[int, bytes] = {}

    def _arrive(self, seq: int, ok: bool) -> None:
        t = time.perf_counter_ns()
        with self._cv:
            if ok:
                self._got[seq] = t
            else:
                self._bad += 1
            self._cv.notify_all()

    def _on_pong(self, msg: BusProbe) -> None:
        self._arrive(msg.seq, self._payloads.get(msg.seq) == msg.payload)

    def _on_bare(self, sample) -> None:
        data = sample.payload.to_bytes()
        seq = struct.unpack_from("<q", data, 0)[0] if len(data) >= 8 else -1
        self._arrive(seq, self._payloads.get(seq) == data)

    def _send(self, mode: str, seq: int, size: int) -> int:
        if mode == "ours":
            payload = self._payloads.setdefault(seq, _payload(seq, size))
            t = time.perf_counter_ns()
            self._ping.put(BusProbe(t_ns=time.time_ns(), seq=seq, sent_ns=t, payload=payload))
        else:
            payload = self._payloads.setdefault(seq, _payload(seq, size))
            t = time.perf_counter_ns()
            self._bare_pub.put(payload)
        return t

    def wait_ready(self, timeout_s: float | None = None) -> None:
        """Until a round trip succeeds in both modes (routes and subscriptions are up)."""
        timeout_s = bus_config().ping.ready_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        seq = -1_000_000
        for mode in MODES:
            while True:
                seq -= 1
                self._send(mode, seq, 16)
                with self._cv:
                    if self._cv.wait_for(lambda: seq in self._got, timeout=0.2):
                        break
                if time.monotonic() > deadline:
                    raise ConfigError(f"no echo within {timeout_s} s on {mode} path: is the echo process reachable?")
        self.reset()

    def reset(self) -> None:
        with self._cv:
            self._got.clear()
            self._payloads.clear()
            self._bad = 0

    def roundtrips(self, mode: str, count: int, size: int, timeout_s: float | None = None) -> dict:
        timeout_s = bus_config().ping.roundtrip_timeout_s if timeout_s is None else timeout_s
        if mode not in MODES:
            raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
        self.reset()
        rtts: list[float] = []
        lost = 0
        for seq in range(count):
            t = self._send(mode, seq, size)
            with self._cv:
                if self._cv.wait_for(lambda: seq in self._got, timeout=timeout_s):
                    rtts.append((self._got[seq] - t) * 1e-9)
                else:
                    lost += 1
        return {"mode": mode, "count": count, "size_bytes": size, "rtt_s": rtts, "lost": lost, "corrupt": self._bad}

    def burst(self, mode: str, count: int, size: int, timeout_s: float | None = None) -> dict:
        timeout_s = bus_config().ping.burst_timeout_s if timeout_s is None else timeout_s
        if mode not in MODES:
            raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
        self.reset()
        for seq in range(count):
            self._payloads[seq] = _payload(seq, size)
        t0 = time.perf_counter_ns()
        for seq in range(count):
            self._send(mode, seq, size)
        with self._cv:
            self._cv.wait_for(lambda: len(self._got) >= count, timeout=timeout_s)
            received = sorted(self._got)
        t1 = max(self._got.values()) if self._got else time.perf_counter_ns()
        dt = (t1 - t0) * 1e-9
        return {
            "mode": mode,
            "count": count,
            "size_bytes": size,
            "received": len(received),
            "lost": count - len(received),
            "corrupt": self._bad,
            "in_order": received == list(range(count)),
            "duration_s": dt,
            "msgs_per_s": len(received) / dt if dt > 0 else float("nan"),
        }


def _payload(seq: int, size: int) -> bytes:
    """``size`` bytes starting with the sequence number (the bare path has no header of its own),
    the rest a pattern that depends on seq, so a swapped or corrupted payload is caught."""
    head = struct.pack("<q", seq)
    if size <= 8:
        return head[:max(size, 0)] if size < 8 else head
    body = bytes((seq + i) & 0xFF for i in range(min(size - 8, 251)))
    reps = (size - 8) // max(len(body), 1) + 1
    return head + (body * reps)[: size - 8]


class EchoProcess:
    """The echo as a child process listening on a free loopback port."""

    def __init__(self, vehicle: str = "ping", endpoint: str | None = None, startup_timeout_s: float | None = None) -> None:
        startup_timeout_s = bus_config().ping.startup_timeout_s if startup_timeout_s is None else startup_timeout_s
        self.endpoint = endpoint or loopback_endpoint()
        self.vehicle = vehicle
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "forkpilot.bus.ping", "--listen", self.endpoint, "--vehicle", vehicle],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            stdin=subprocess.PIPE,
            text=True,
        )
        line = self._readline(startup_timeout_s)
        if line.strip() != "ready":
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            self.close()
            raise ConfigError(f"echo process did not start on {self.endpoint}: {line.strip() or err.strip()[-300:]}")

    def _readline(self, timeout_s: float) -> str:
        out: list[str] = []
        t = threading.Thread(target=lambda: out.append(self.proc.stdout.readline()), daemon=True)
        t.start()
        t.join(timeout_s)
        return out[0] if out else ""

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()  # the echo exits when its stdin closes
                self.proc.wait(timeout=10)
            except (subprocess.TimeoutExpired, OSError):
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()

    def __enter__(self) -> "EchoProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m forkpilot.bus.ping", description="Zenoh echo for forkpilot bus ping.")
    ap.add_argument("--listen", required=True, help="endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--vehicle", default="ping")
    args = ap.parse_args(argv)
    tune_malloc_for_large_messages()
    bus = ZenohBus(args.vehicle, listen=[args.listen])
    Echo(bus)
    print("ready", flush=True)
    try:
        sys.stdin.read()  # until the parent closes our stdin (or dies)
    except KeyboardInterrupt:
        pass
    bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
