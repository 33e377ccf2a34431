"""Both ends of the protocol under arbitrary bytes (hypothesis).

The device side: whatever stream a host sends (garbage, overlong lines, frames cut anywhere
across reads, repeated frames), the emulator never crashes, keeps a bounded buffer, and
executes each request that arrives whole exactly once however often it is repeated with its id.
The host side: whatever noise the line adds around the device's replies (garbage, stale
replies to other ids, a reply split across reads, an overlong line), a pulse over the serial
stage either gives the clean line's result with the device executing it once, or ends in one
BackendError, in bounded time.
"""
import math
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nanopos_cli.backends.emulator import Device
from nanopos_cli.backends.emulator_server import answer
from nanopos_cli.backends.protocol import MAX_LINE, Reply, Request, split_lines
from nanopos_cli.backends.serial_stage import SerialStage
from nanopos_cli.config.loading import load_profile
from nanopos_cli.errors import BackendError

PROFILE = load_profile("paper").model


def _pulse(rid: int, width_ms: int) -> bytes:
    return Request(rid, "pulse", ("342.5", f"{width_ms / 1000:.3f}", "0", "0", "0")).encode()


pieces = st.one_of(
    st.binary(max_size=40),                                     # noise
    st.builds(_pulse, st.integers(0, 30), st.integers(1, 20)),   # whole pulse requests
    st.sampled_from([Request(7, "pos", ("1",)).encode(), Request(8, "status", ()).encode()]),
    st.just(b"#" * (MAX_LINE + 10)),                             # an overlong line
    st.sampled_from([b"\n", b"\r\n", b"\r"]),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stream=st.lists(pieces, max_size=25), cuts=st.lists(st.integers(0, 20000), max_size=8))
def test_the_device_executes_each_whole_request_once_whatever_the_stream(stream, cuts):
    data = b"".join(stream)
    device = Device(PROFILE)
    buf, sent = b"", []
    bounds = sorted({0, len(data), *(c % (len(data) + 1) for c in cuts)})
    for a, b in zip(bounds, bounds[1:]):           # the stream as it arrives, read by read
        buf = answer(device, buf + data[a:b], sent.append, time.monotonic)
        assert len(buf) <= MAX_LINE + 40
    # the lines of the stream, whatever the reads (an overlong line is refused whole, its
    # tail never taken for a frame); a repeated id is answered from the cache
    # (a pulse whose id a query took first is answered from the query's cached reply)
    frames = {_pulse(r, w) for r in range(31) for w in range(1, 21)}
    queries = {Request(7, "pos", ("1",)).encode(), Request(8, "status", ()).encode()}
    lines, _ = split_lines(data)
    first: dict[int, bool] = {}
    for line in lines:
        if line + b"\n" in frames or line + b"\n" in queries:
            first.setdefault(int(line[1:3]), line + b"\n" in frames)
    assert device.executed["pulse"] == sum(first.values())
    for reply in sent:                              # every reply is a frame the host can read
        assert reply.endswith(b"\n") and len(reply) < MAX_LINE


class NoisyLine:
    """A serial port to a Device, adding the drawn noise around each reply and cutting each
    reply into the drawn reads."""

    def __init__(self, device: Device, noise: list[tuple[bytes, int]]):
        self.device, self.noise, self.k = device, noise, 0
        self.out = b""
        self.in_waiting = 0

    def write(self, data: bytes) -> None:
        lines, _ = split_lines(data)
        for line in lines:
            rep = self.device.handle(line, 0.0)
            if rep is None:
                continue
            before, cut = self.noise[self.k % len(self.noise)] if self.noise else (b"", 0)
            self.k += 1
            self.out += before + rep
            self.in_waiting = min(len(self.out), max(1, cut))

    def read(self, n: int) -> bytes:
        chunk, self.out = self.out[:n], self.out[n:]
        self.in_waiting = min(len(self.out), 7)
        return chunk

    def close(self) -> None:
        pass


def _stage(port) -> SerialStage:
    from nanopos_cli.config.limits import Limits
    return SerialStage("fuzz://", Limits(-0.01, 0.01, 400, 24, 1e-4, 1.0), 2.5e-9, port=port,
                       poll_s=0.0)


noise = st.tuples(
    st.one_of(st.binary(max_size=30),
              st.builds(lambda r: Reply(r, True, False, (), ("x=1",)).encode(),
                        st.integers(0, 99)),       # a stale reply to another id
              st.just(b"!" * (MAX_LINE + 5) + b"\n"),
              st.just(b"?" * (MAX_LINE + 5)),         # overlong, no line end
              st.just(b"")),
    st.integers(1, 60))


@pytest.fixture(scope="module")
def clean():
    device = Device(PROFILE)
    stage = _stage(NoisyLine(device, []))
    return stage.pulse(342.5, 0.01, None), dict(device.executed)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(noise=st.lists(noise, min_size=1, max_size=12))
def test_a_pulse_through_any_noise_is_the_clean_one_or_one_error(noise, clean):
    result, executed = clean
    device = Device(PROFILE)
    t0 = time.monotonic()
    try:
        stage = _stage(NoisyLine(device, noise))
        stage.link.timeout_s = 0.01              # a lost reply costs 10 ms here, not 0.5 s
        got = stage.pulse(342.5, 0.01, None)
    except BackendError:
        assert device.executed["pulse"] <= 1
    else:
        assert device.executed == executed
        assert len(stage.link._buf) <= MAX_LINE
        assert got.displacement_m == result.displacement_m
        assert math.isclose(got.samples["time_s"][-1], result.samples["time_s"][-1])
    assert time.monotonic() - t0 < 60
