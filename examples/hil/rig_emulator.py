"""Rig emulator: a separate process playing a single-wheel test rig with a force-torque sensor, as a DCP slave.

    python examples/hil/rig_emulator.py examples/hil/rig.yaml [--port P] [--host 127.0.0.1 [--allow IP ..]]
                                      [--description-out PATH]

RIG.yaml is a slave file as ``cosim serve`` takes it (``wheel``, ``gravity``, ``soil``, ``contact``: the tier
that plays the wheel on the soil, ``dcp``: name, host, port) plus what makes it a rig::

    rig:
      latency_s: 0.005        # each output datagram leaves this long after its sample was taken ...
      jitter_s: 0.001         # ... plus a uniform spread in [-jitter_s, +jitter_s] (half-width; never before
                              #     the sample, and never overtaking the one before: the order is kept)
      force_noise_N: 2.0      # std dev of the Gaussian sensor noise on each force component
      torque_noise_Nm: 0.05   # std dev of the Gaussian sensor noise on each torque component
      seed: 1                 # of the noise and jitter streams: the same rig gives the same noise each session
      clock_drift_ppm: 0.0    # the rig's clock runs at (1 + drift * 1e-6) of the master's

The rig always serves in SRT: from STC_run it steps on its own clock at the configured time resolution with
the latest wheel state the master sent, and sends each sample through the delay line. Besides the tier's
diagnostics it reports ``input_time_s``: the master's time of the wheel state a sample was computed from, so
that the master's timeseries.csv shows the lag (t - front.input_time_s) step by step. The description is
written beside RIG.yaml (``rig.dcpSlaveDescription.xml``) with the port bound; its text states the latency,
jitter and noise. SIGINT/SIGTERM stop it with exit code 0 and its counters printed.
"""
from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import logging
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path
from time import perf_counter

import numpy as np

from cosim.contract import WRENCH_SIZE, Diagnostic, StepResult
from cosim.dcp.description import canonical_description
from cosim.dcp.server import DcpSlaveServer
from cosim.errors import ConfigError, CosimError
from cosim.slave import ContactSlave
from cosim_app.config import NON_NEGATIVE, SIGNED, _Section, load_yaml, read_dataclass
from cosim_app.registry import make_slave
from cosim_app.serve import default_description_path, parse_serve, warm_up, write_description

INPUT_TIME = Diagnostic("input_time_s", "s", "master time of the wheel state this sample was computed from")
DELAY_COUNTERS = ("delayed", "max_queued")


@dataclass(frozen=True)
class RigSettings:
    """``rig:``: what the emulated rig adds to the tier (see the module docstring)."""

    latency_s: float = field(default=0.0, metadata=NON_NEGATIVE)
    jitter_s: float = field(default=0.0, metadata=NON_NEGATIVE)  # half-width of a uniform spread
    force_noise_N: float = field(default=0.0, metadata=NON_NEGATIVE)  # std dev per component
    torque_noise_Nm: float = field(default=0.0, metadata=NON_NEGATIVE)  # std dev per component
    seed: int = field(default=0, metadata=NON_NEGATIVE)
    clock_drift_ppm: float = field(default=0.0, metadata={"min_exclusive": -1e6, **SIGNED})

    def text(self) -> str:
        """How the description's text states the rig."""
        return (f"rig emulator: output datagrams delayed {self.latency_s * 1e3:g} ms + uniform jitter "
                f"+-{self.jitter_s * 1e3:g} ms (order kept); Gaussian sensor noise std dev {self.force_noise_N:g} N "
                f"per force and {self.torque_noise_Nm:g} N.m per torque component (seed {self.seed}); clock drift "
                f"{self.clock_drift_ppm:g} ppm")


class DelayLine:
    """Datagrams sent ``latency_s`` + U(-jitter_s, jitter_s) (at least 0) after they were handed over, in the
    order they were handed over (a FIFO: a datagram never leaves before the one ahead of it)."""

    def __init__(self, sock, latency_s: float, jitter_s: float, rng: np.random.Generator, clock=perf_counter):
        self.sock, self.latency_s, self.jitter_s, self.rng, self.clock = sock, latency_s, jitter_s, rng, clock
        self.queue = collections.deque()
        self.counters = dict.fromkeys(DELAY_COUNTERS, 0)
        self._last_due_s = -np.inf

    def sendto(self, datagram, address) -> None:
        """Queued (as the socket's sendto would send it): the datagram is copied, the caller may reuse its buffer."""
        delay_s = max(0.0, self.latency_s + self.jitter_s * self.rng.uniform(-1.0, 1.0))
        due_s = max(self.clock() + delay_s, self._last_due_s)
        self._last_due_s = due_s
        self.queue.append((due_s, bytes(datagram), address))
        self.counters["delayed"] += 1
        self.counters["max_queued"] = max(self.counters["max_queued"], len(self.queue))

    @property
    def next_due_s(self) -> float | None:
        return self.queue[0][0] if self.queue else None

    def flush(self, now_s: float) -> int:
        """Sends the datagrams due by ``now_s``; how many."""
        queue, sent = self.queue, 0
        while queue and queue[0][0] <= now_s:
            _, datagram, address = queue.popleft()
            self.sock.sendto(datagram, address)
            sent += 1
        return sent


class SensedWheel(ContactSlave):
    """The tier seen through the rig's force-torque sensor: seeded Gaussian noise added to each wrench component;
    diagnostics: the tier's, then ``input_time_s`` (set by the server: the tier does not know the master's time)."""

    def __init__(self, tier: ContactSlave, force_noise_N: float, torque_noise_Nm: float, seed: int):
        self.tier, self.seed = tier, seed
        self.info = dataclasses.replace(tier.info, diagnostics=(*tier.info.diagnostics, INPUT_TIME))
        self._noise_scale = np.repeat([force_noise_N, torque_noise_Nm], 3)
        self.input_time_s = 0.0

    def setup(self, wheel, soil) -> None:
        super().setup(wheel, soil)
        self.tier.setup(wheel, soil)
        self._rng = np.random.default_rng([self.seed, 0])
        self._noise = np.zeros(WRENCH_SIZE)
        self._values = np.zeros(WRENCH_SIZE + len(self.info.diagnostics))
        self._result = StepResult.over(self._values)

    def start(self, t0_s: float) -> None:
        self.tier.start(t0_s)

    def do_step(self, step) -> StepResult:
        result = self.tier.do_step(step)
        self._rng.standard_normal(out=self._noise)
        values = self._values
        values[0:3] = result.wrench.force_N
        values[3:6] = result.wrench.torque_Nm
        values[:WRENCH_SIZE] += self._noise * self._noise_scale
        values[WRENCH_SIZE:-1] = result.diagnostics
        values[-1] = self.input_time_s
        return self._result

    def end(self) -> None:
        self.tier.end()


class RigServer(DcpSlaveServer):
    """A DCP slave in SRT on its own (drifting) clock whose output datagrams go through a DelayLine."""

    def __init__(self, make_wheel, wheel, soil, description, rig: RigSettings, host="127.0.0.1", port=0, allow=None):
        super().__init__(make_wheel, wheel, soil, description, host, port, "SRT", allow)
        self.rig = rig
        self.delay = DelayLine(self.sock, rig.latency_s, rig.jitter_s, np.random.default_rng([rig.seed, 1]))

    def serve_once(self, timeout_s: float | None = None) -> bool:
        now_s = perf_counter()
        sent = self.delay.flush(now_s)
        due_s = self.delay.next_due_s
        if due_s is not None:
            timeout_s = max(0.0, due_s - now_s) if timeout_s is None else min(timeout_s, max(0.0, due_s - now_s))
        return super().serve_once(timeout_s) or sent > 0

    def _send_data(self) -> None:
        # the server's outputs, packed as it packs them, handed to the delay line instead of the socket
        sock, self.sock = self.sock, self.delay
        try:
            super()._send_data()
        finally:
            self.sock = sock

    def _step(self, t_s: float, step_s: float) -> bool:
        self._slave.input_time_s = float(self._inputs[0])
        return super()._step(t_s, step_s)

    def _run(self, request, address):
        response = super()._run(request, address)
        if self._clock is not None:  # RUNNING: a rig second lasts 1 / (1 + drift) master seconds
            self._clock.period_s /= 1.0 + self.rig.clock_drift_ppm * 1e-6
        return response

    @property
    def figures(self) -> dict:
        return {**self.counters, **self.delay.counters, "queued_at_end": len(self.delay.queue)}


# -- the rig file and the command --------------------------------------------------------------------------
def load_rig(path):
    """(the cosim serve spec of RIG.yaml without its ``rig`` section, RigSettings)."""
    path = Path(path)
    data = load_yaml(path, "rig emulator")
    if not isinstance(data, dict):
        raise ConfigError("", f"{path}: expected a mapping at the top level")
    data = dict(data)
    rig = read_dataclass(_Section(data.pop("rig", None), "rig"), RigSettings)
    return parse_serve(data, path), rig


def build_rig_server(spec, rig: RigSettings, allow=None) -> RigServer:
    """The rig's server for a checked spec (as cosim_app.serve.build_server, the tier behind the sensor)."""
    def make_wheel():
        return SensedWheel(make_slave(spec.contact), rig.force_noise_N, rig.torque_noise_Nm, rig.seed)

    warm_up(spec)  # the tier's kernels compile now, not in the master's first step (longer than its timeout)
    info = make_wheel().info
    description = canonical_description(spec.name, spec.uuid, spec.host, spec.port, info.diagnostics,
                                        info.terrain == "plane", spec.wheel.radius_m, spec.wheel.width_m,
                                        op_modes=("SRT",))
    description = dataclasses.replace(description, description=f"{description.description}; {rig.text()}")
    return RigServer(make_wheel, spec.wheel, spec.soil, description, rig, spec.host, spec.port, allow)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description="Emulate a single-wheel test rig as a DCP slave (SRT).")
    parser.add_argument("rig", help="RIG.yaml: wheel, gravity, soil, contact, dcp (as cosim serve) and rig")
    parser.add_argument("--host", help="address to bind (default: dcp.host or 127.0.0.1)")
    parser.add_argument("--port", type=int, help="UDP port (default: dcp.port; 0: a free one)")
    parser.add_argument("--allow", nargs="+", default=[], metavar="IP",
                        help="master addresses served (required for a non-loopback --host)")
    parser.add_argument("--description-out", metavar="PATH",
                        help="where to write the description (default: <RIG>.dcpSlaveDescription.xml beside it)")
    return parser


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        spec, rig = load_rig(args.rig)
        spec = dataclasses.replace(spec, host=args.host or spec.host, port=spec.port if args.port is None else args.port)
        server = build_rig_server(spec, rig, args.allow or None)
        with _stopped_by_signal(server) as received:
            try:
                _announce(server, spec, rig, args.description_out or default_description_path(args.rig))
                server.serve_forever()
            finally:
                server.close()
    except CosimError as exc:
        print(f"error: {args.rig}: {exc}", file=sys.stderr)
        return 2
    figures = ", ".join(f"{k} {v}" for k, v in server.figures.items() if v)
    print(f"stopped by {received[0]}; {figures or 'nothing received'}", flush=True)
    return 0


def _announce(server: RigServer, spec, rig: RigSettings, description_path) -> None:
    """The description written (the port bound) and the lines saying how a rover wheel uses it."""
    path = write_description(server, description_path)
    print(f"emulating a rig with {spec.contact.type} for wheel radius {spec.wheel.radius_m:g} m, width "
          f"{spec.wheel.width_m:g} m on {server.address} (SRT; {rig.text()}); description: {path}")
    print(f"a rover wheel uses it with:\n  contact: {{type: dcp, description: {path}, address: {server.address}, "
          f"op_mode: SRT}}", flush=True)


@contextlib.contextmanager
def _stopped_by_signal(server: RigServer):
    """SIGINT and SIGTERM stop ``server`` (installed before the description announces it); yields the list that
    gets the signal's name."""
    received = []

    def note(signum, frame):
        received.append(signal.Signals(signum).name)
        server.stop.set()

    previous = {s: signal.signal(s, note) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
