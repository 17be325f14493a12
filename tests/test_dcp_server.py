"""cosim.dcp.server and `cosim serve`: the DCP slave side, driven from the test with cosim.dcp.pdu's codec.

The server runs on a thread on a free loopback port; the test plays the master (its requests, checked replies).
"""
from __future__ import annotations

import contextlib
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from contact_slaves.bekker import BekkerParameters, BekkerSlave
from contact_slaves.penalty import PenaltyParameters, PenaltySlave
from contact_slaves.scm import ScmSlave
from cosim.contract import ContactPlane, StepInput, WheelSpec, WheelState
from cosim.dcp import pdu as dcp
from cosim.dcp.description import canonical_description, read_slave_description
from cosim.dcp.pdu import ErrorCode, State
from cosim.dcp.server import OUTCOMES, DcpSlaveServer
from cosim.errors import ConfigError
from cosim.terrain import SoilParameters

ROOT = Path(__file__).resolve().parents[1]
WHEEL = WheelSpec("front", 0.125, 0.125, 2.0, 12, 0.010, 25.0, 1.62)
SOIL = SoilParameters()
# a wheel 5 mm into level ground, rolling forward with some slip
STATE = np.array([0.5, 0.0, 0.120, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0.08, 0.0, -0.001, 0.0, 1.0, 0.0])
PLANE = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 5.0])


def _description(slave, op_mode="NRT"):
    return canonical_description("front", uuid.uuid4(), "127.0.0.1", 1, slave.info.diagnostics,
                                 slave.info.terrain == "plane", WHEEL.radius_m, WHEEL.width_m, op_modes=(op_mode,))


@contextlib.contextmanager
def served(make_slave=lambda: BekkerSlave(BekkerParameters()), op_mode="NRT", **options):
    probe = make_slave()
    server = DcpSlaveServer(make_slave, WHEEL, SOIL, _description(probe, op_mode), op_mode=op_mode, **options)
    thread = threading.Thread(target=server.serve_forever, args=(0.01,), daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.stop.set()
        thread.join(5)
        server.close()


class Master:
    """The test's side of a session: numbered requests, decoded replies."""

    def __init__(self, server, host="127.0.0.1"):
        self.server, self.seq, self.data_seq = server, 0, 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.settimeout(2.0)
        self.port = self.sock.getsockname()[1]
        self.uuid = uuid.UUID(server.description.uuid).bytes
        self.vr = {v.name: v.value_reference for v in server.description.variables}

    def close(self):
        self.sock.close()

    def send(self, datagram: bytes):
        self.sock.sendto(datagram, (self.server.host, self.server.port))

    def request(self, make, *fields):
        """Sends make(seq, 1, *fields) as the next request; the reply."""
        self.seq += 1
        self.last = dcp.encode(make(self.seq, 1, *fields))
        self.send(self.last)
        return self.receive()

    def receive(self):
        return dcp.decode(self.sock.recv(70000))

    def nothing_arrives(self, within_s=0.1) -> bool:
        self.sock.settimeout(within_s)
        try:
            self.sock.recv(70000)
            return False
        except socket.timeout:
            return True
        finally:
            self.sock.settimeout(2.0)

    def ack(self, make, *fields):
        reply = self.request(make, *fields)
        assert reply == dcp.Ack(self.seq, 1), reply
        return reply

    def notified(self, state):
        assert self.receive() == dcp.StateChanged(1, state)

    def configure(self, inputs, outputs, resolution=(1, 1000)):
        """register .. CONFIGURED with ``inputs`` / ``outputs`` (variable names) in pos order."""
        self.ack(dcp.Register, State.ALIVE, self.uuid, self.server.op_mode)
        self.ack(dcp.TimeRes, *resolution)
        self.ack(dcp.Steps, 1, 1)
        self.ack(dcp.Steps, 2, 1)
        for pos, name in enumerate(inputs):
            self.ack(dcp.ConfigInput, 1, pos, self.vr[name], dcp.DataType.FLOAT64)
        for pos, name in enumerate(outputs):
            self.ack(dcp.ConfigOutput, 2, pos, self.vr[name])
        self.ack(dcp.SourceNetworkInformation, 1, dcp.TransportProtocol.UDP_IPV4, self.server.port, "127.0.0.1")
        self.ack(dcp.TargetNetworkInformation, 2, dcp.TransportProtocol.UDP_IPV4, self.port, "127.0.0.1")
        self.ack(dcp.Prepare, State.CONFIGURATION)
        self.notified(State.PREPARED)
        self.ack(dcp.Configure, State.PREPARED)
        self.notified(State.CONFIGURED)

    def run(self, start_time=0):
        self.ack(dcp.Run, State.CONFIGURED, start_time)
        self.notified(State.SYNCHRONIZED)
        self.ack(dcp.Run, State.SYNCHRONIZED, start_time)

    def send_inputs(self, values, seq=None):
        seq = self.data_seq if seq is None else seq
        self.send(dcp.encode(dcp.Data(seq, 1, np.asarray(values, "<f8").tobytes())))
        self.data_seq = (seq + 1) & 0xFFFF

    def step(self, values, state=State.RUNNING) -> np.ndarray:
        """One NRT step: inputs, do_step, send_outputs; the outputs."""
        self.send_inputs(values)
        self.ack(dcp.DoStep, state, 1)
        self.notified(State.COMPUTED)
        self.ack(dcp.SendOutputs, State.COMPUTED)
        data = self.receive()
        assert isinstance(data, dcp.Data) and data.data_id == 2, data
        self.notified(State.RUNNING)
        return np.frombuffer(data.payload, "<f8")

    def finish(self):
        self.ack(dcp.Stop, State.RUNNING)
        self.notified(State.STOPPED)
        self.ack(dcp.Deregister, State.STOPPED)


@pytest.fixture
def master_of():
    masters = []

    def make(server, **kw):
        masters.append(Master(server, **kw))
        return masters[-1]

    yield make
    for m in masters:
        m.close()


def _names(description, causality):
    return [v.name for v in description.variables if v.causality == causality]


def _own_step(slave, t_s, step_s, state=STATE, plane=PLANE):
    """The tier's own result for the same input, called directly (the reference)."""
    slave.setup(WHEEL, SOIL)
    slave.start(0.0)
    wheel_state = WheelState.from_array("front", t_s, state)
    result = slave.do_step(StepInput(t_s, step_s, wheel_state, ContactPlane(plane.copy())))
    return np.concatenate((result.wrench.force_N, result.wrench.torque_Nm, result.diagnostics))


# -- the session ------------------------------------------------------------------------------------------
def test_nrt_session_register_to_deregister_and_outputs_equal_the_tiers_own_step(master_of):
    expected = _own_step(BekkerSlave(BekkerParameters()), 0.25, 0.001)  # first: it compiles the kernel
    with served() as server:
        master = master_of(server)
        inputs, outputs = _names(server.description, "input"), _names(server.description, "output")
        master.configure(inputs, outputs)
        assert server.state == State.CONFIGURED
        master.run()
        values = np.concatenate(([0.25], STATE, PLANE))
        first = master.step(values)
        second = master.step(values)
        master.finish()
        assert server.state == State.ALIVE
        counters = dict(server.counters)
    assert expected[2] > 0  # the reference carries load: the comparison means something
    assert first.tobytes() == expected.tobytes()
    assert second.tobytes() == expected.tobytes()
    assert counters["data_in"] == 2 and counters["data_out"] == 2
    assert counters["missing_inputs"] == counters["lost"] == counters["nacks"] == 0
