"""DCP slave side: one contract slave of this project served as a DCP 1.0 slave on one UDP/IPv4 socket.

The session, as the server answers it (slave id 1; every request gets RSP_ack or RSP_nack(error code), INF_state
RSP_state_ack, INF_error RSP_error_ack; NTF_state_changed only for the transitions the slave makes itself)::

    ALIVE --STC_register(uuid, op mode)--> CONFIGURATION        CFG_time_res, CFG_steps, CFG_input, CFG_output,
                                                                CFG_source/target_network_information, CFG_clear
    CONFIGURATION --STC_prepare--> PREPARING -> PREPARED (NTF)  the configuration is checked here: an incomplete
                                                                one is NACKed and the slave stays in CONFIGURATION
    PREPARED --STC_configure--> CONFIGURING -> CONFIGURED (NTF) a fresh slave: setup(wheel, soil)
    CONFIGURED --STC_run--> SYNCHRONIZING -> SYNCHRONIZED (NTF) slave.start(t0 = 0)
    SYNCHRONIZED --STC_run--> RUNNING
    NRT: RUNNING|COMPUTED --STC_do_step(k)--> COMPUTING -> COMPUTED (NTF)   one slave step of k time resolutions
         COMPUTED --STC_send_outputs--> SENDING_D -> RUNNING (NTF)          Data(outputs) sent before the NTF
    SRT: in RUNNING the slave steps on its own clock every steps*numerator/denominator s (integer slots on
         perf_counter from STC_run's start_time) with the latest inputs and sends Data(outputs) each step
    ... --STC_stop--> STOPPING -> STOPPED (NTF)                 slave.end()
    STOPPED|CONFIGURATION|ERROR_RESOLVED --STC_deregister--> ALIVE (ready for the next master)
    a failing slave call: -> ERROR_HANDLING (NTF) -> ERROR_RESOLVED (NTF); STC_reset -> CONFIGURATION

A step's input is the latest Data(inputs) (the configured variables in `pos` order, float64): the wheel state
(and the contact plane for a slave that needs it) and, if mapped, `time_s` (else t = n * numerator/denominator
for the integer count n of time resolutions stepped). A request whose seq is among the last 8 the registered
master got acknowledged (RSP_ack, RSP_state_ack, RSP_error_ack) is a retransmission: its response is sent again
and nothing is executed. A NACKed request is not remembered: sent again, it is executed then (the master
pipelines STC_do_step and STC_send_outputs; a send_outputs NACKed because its do_step was lost or came behind it
is executed when it comes again after the do_step). Data sequence ids are checked
(`counters`: lost, duplicated, reordered; a step without a new input counts as missing_inputs and uses the
last one).

Security: binds 127.0.0.1 by default; another address needs an allow-list of master IPs. Every datagram is
length- and type-checked (cosim.dcp.pdu) before use; a malformed request from the registered master gets a
RSP_nack with the decoder's error code, anything else malformed, from an address not allowed or not a request
is dropped; all counted, nothing unpickled or evaluated.
"""
from __future__ import annotations

import copy
import ipaddress
import logging
import select
import socket
import struct
import threading
import time
import uuid

import numpy as np

from ..contract import (CONTACT_PLANE, NO_TERRAIN, TERRAIN_WINDOW, WRENCH_SIZE, ContactPlane, StepInput, WheelState)
from ..errors import ConfigError
from ..slave import ContactSlave
from . import pdu as dcp
from .description import CANONICAL_INPUTS, CANONICAL_PLANE_INPUTS, WRENCH_OUTPUTS
from .pdu import ErrorCode, PduType, State

log = logging.getLogger(__name__)

SLAVE_ID = 1
# the canonical variables (cosim.dcp.description) in the order of the server's input array
INPUTS = tuple(name for _, names, _ in CANONICAL_INPUTS + CANONICAL_PLANE_INPUTS for name in names)
_STATE_END, _PLANE = 19, slice(19, len(INPUTS))  # time_s, then the wheel state (18), then the plane (8)

# what every received datagram ends as (they add up to `datagrams`), then the other figures
OUTCOMES = ("forbidden", "oversized", "malformed", "unexpected", "foreign", "requests", "retransmissions",
            "data_in", "duplicated", "reordered")
COUNTERS = ("datagrams", *OUTCOMES, "nacks", "lost", "missing_inputs", "data_out", "late_slots", "slave_errors",
            "dropped_registrations")
REGISTRATION_TIMEOUT_S = 5.0  # a registered master silent this long while the slave waits for it is dropped

_ANSWERS_KEPT = 8  # acknowledged requests whose responses are kept for retransmissions (a pipelined step: 2)
_NACK = PduType.RSP_NACK
_DATA_STATES = frozenset((State.CONFIGURED, State.INITIALIZED, State.SYNCHRONIZING, State.SYNCHRONIZED,
                          State.RUNNING, State.COMPUTING, State.COMPUTED, State.SENDING_D))
_STOPPABLE = frozenset((State.PREPARED, State.CONFIGURED, State.INITIALIZED, State.SYNCHRONIZED, State.RUNNING,
                        State.COMPUTED))
_CONFIGURATION = frozenset((State.CONFIGURATION,))
# the states in which the slave waits for its master's next request (not stepping for it: in NRT a master may
# compute its own step for long, in SRT it may only listen), where a silent master's registration times out
_WAITING_FOR_MASTER = frozenset((State.CONFIGURATION, State.PREPARED, State.CONFIGURED, State.INITIALIZED,
                                 State.STOPPED, State.ERROR_RESOLVED))
_NTF = {state: dcp.encode(dcp.StateChanged(SLAVE_ID, state)) for state in State}
# the two requests of every NRT step, read without a dataclass (the layouts of cosim.dcp.pdu; the session tests
# send them encoded by it), and the ACK they get
_DO_STEP, _SEND_OUTPUTS, _ACK = struct.Struct("<BHBBI"), struct.Struct("<BHBB"), struct.Struct("<BHB")


class _StepRequest:
    """STC_do_step / STC_send_outputs as read on the hot path: one reused object each, fields set in place."""

    __slots__ = ("seq", "receiver", "state", "steps")


class _DoStep(_StepRequest):
    __slots__ = ()


class _SendOutputs(_StepRequest):
    __slots__ = ()


class _Refused(Exception):
    """A request the slave answers with RSP_nack(code)."""

    def __init__(self, code: ErrorCode):
        self.code = code


class DcpSlaveServer:
    """Serves one non-deforming contract slave as a DCP slave to one master at a time.

    ``slave``: a ContactSlave (each session after the first gets a deep copy of it as it was given) or a
    function making one (called once per session); ``wheel``/``soil``: what its setup receives;
    ``description``: its SlaveDescription (cosim.dcp.description: uuid, variables, max PDU size). ``allow``: the
    master IPs served (default: loopback addresses only; required for a non-loopback ``host``).
    """

    def __init__(self, slave, wheel, soil, description, host: str = "127.0.0.1", port: int = 0,
                 op_mode: str = "NRT", allow=None, registration_timeout_s: float = REGISTRATION_TIMEOUT_S):
        self._spare, self._new_slave = _first_and_factory(slave)
        self.info = self._spare.info
        _refuse_terrain_window(self.info)
        self.wheel, self.soil, self.description = wheel, soil, description
        self.op_mode = _op_mode(op_mode)
        self._allowed = _address_filter(host, allow)
        self._uuid = uuid.UUID(description.uuid).bytes
        self._input_index_of, self._output_index_of = _variable_indices(description, self.info)
        self._start_inputs = _start_inputs(description, self._input_index_of)
        if not registration_timeout_s > 0.0:
            raise ConfigError("registration_timeout_s", f"must be > 0 s, got {registration_timeout_s!r}")
        self.registration_timeout_s = registration_timeout_s
        self._max_pdu_bytes = min(description.max_pdu_size or dcp.MAX_DATAGRAM_BYTES, dcp.MAX_DATAGRAM_BYTES)
        self.sock = _bound_socket(host, port)
        self.host, self.port = self.sock.getsockname()
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.stop = threading.Event()
        self.last_error, self._error = "", ErrorCode.NONE
        self._buffer = bytearray(dcp.MAX_DATAGRAM_BYTES + 1)
        self._view = memoryview(self._buffer)
        self._make_step_input()
        self._handlers = self._handler_table()
        self._do_step_request, self._send_outputs_request = _DoStep(), _SendOutputs()
        self._master = self._slave = self._clock = None
        self._heard_at = 0.0  # perf_counter of the registered master's last datagram
        self._answered, self._answers = None, {}  # the address the kept responses went to; seq -> response
        self.state = State.ALIVE
        self._clear_configuration()

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    # -- serving -------------------------------------------------------------------------------------------
    def serve_forever(self, poll_s: float = 0.05) -> None:
        """Serve until ``stop`` is set (checked every ``poll_s``)."""
        while not self.stop.is_set():
            self.serve_once(poll_s)

    def serve_once(self, timeout_s: float | None = None) -> bool:
        """Handle one datagram or, in SRT, one due step, waiting at most ``timeout_s``; False if nothing came."""
        if self._clock is not None:
            wait_s = self._clock.due_s - time.perf_counter()
            if wait_s <= 0.0:
                self._real_time_step()
                return True
            timeout_s = wait_s if timeout_s is None else min(timeout_s, wait_s)
        if self._master is not None and self.state in _WAITING_FOR_MASTER:
            silent_s = time.perf_counter() - self._heard_at
            if silent_s >= self.registration_timeout_s:
                self._drop_registration(silent_s)
                return True
            wait_s = self.registration_timeout_s - silent_s
            timeout_s = wait_s if timeout_s is None else min(timeout_s, wait_s)
        if not select.select((self.sock,), (), (), timeout_s)[0]:
            return False
        try:
            size, address = self.sock.recvfrom_into(self._buffer)
        except BlockingIOError:  # woken for nothing
            return False
        except ConnectionError:  # an ICMP error of an earlier send: in SRT, the master is gone
            if self._clock is not None:
                self._drop_registration(time.perf_counter() - self._heard_at, "its port is unreachable")
            return False
        if address == self._master:
            self._heard_at = time.perf_counter()
        self._receive(size, address)
        return True

    def _drop_registration(self, silent_s: float, why: str = "") -> None:
        """The registered master is gone: back to ALIVE, ready for the next one (logged, counted)."""
        host, port = self._master
        log.warning("master %s:%d %s in %s: registration dropped", host, port,
                    why or f"silent for {silent_s:.3g} s", self.state.name)
        self.counters["dropped_registrations"] += 1
        self._release_master()
        self._answered, self._answers = None, {}  # nobody re-sends to a dropped session
        self._clear_configuration()

    def _release_master(self) -> None:
        """The session's end: the slave ended, no master, ALIVE."""
        self._end_slave()
        self._master, self.state, self._clock = None, State.ALIVE, None

    def close(self) -> None:
        """Stop serving, end a live slave, close the socket (call once serve_forever has returned)."""
        self.stop.set()
        self._end_slave()
        self.sock.close()

    def _receive(self, size: int, address) -> None:
        counters = self.counters
        counters["datagrams"] += 1
        if not self._allowed(address[0]):
            counters["forbidden"] += 1
        elif size > self._max_pdu_bytes:
            counters["oversized"] += 1
            self._nack_unreadable(ErrorCode.NOT_SUPPORTED_PDU_SIZE, self._buffer[0],
                                  int.from_bytes(self._buffer[1:3], "little") if size >= 3 else None, address)
        elif size and self._buffer[0] == PduType.DAT_INPUT_OUTPUT:
            self._on_data(size, address)
        elif not self._on_step_request(size, address):
            self._on_request(self._view[:size], address)

    # -- data -----------------------------------------------------------------------------------------------
    def _on_data(self, size: int, address) -> None:
        counters = self.counters
        if address != self._master:
            counters["foreign"] += 1
            return
        header = dcp.data_header(self._view[:size])
        if header is None:
            counters["malformed"] += 1
            return
        seq, data_id = header
        if data_id != self._input_id or self.state not in _DATA_STATES:
            counters["unexpected"] += 1
        elif size != self._input_bytes:
            counters["malformed"] += 1
        elif self._input_sequence.accept(seq):  # newer than the last taken; older ones dropped, counted
            np.put(self._inputs, self._input_index, self._input_payload)
            self._fresh_input = True
            counters["data_in"] += 1

    # -- requests -------------------------------------------------------------------------------------------
    def _on_step_request(self, size: int, address) -> bool:
        """An STC_do_step or STC_send_outputs of exactly its length: handled as any request (False: not one)."""
        kind = self._buffer[0]
        if kind == PduType.STC_DO_STEP and size == _DO_STEP.size:
            request = self._do_step_request
            _, request.seq, request.receiver, request.state, request.steps = _DO_STEP.unpack_from(self._buffer)
        elif kind == PduType.STC_SEND_OUTPUTS and size == _SEND_OUTPUTS.size:
            request = self._send_outputs_request
            _, request.seq, request.receiver, request.state = _SEND_OUTPUTS.unpack_from(self._buffer)
        else:
            return False
        self._dispatch(request, self._handlers[type(request)], address)
        return True

    def _on_request(self, datagram, address) -> None:
        try:
            request = dcp.decode(datagram)
        except dcp.PduError as exc:
            self.counters["malformed"] += 1
            self._nack_unreadable(exc.code, exc.type_id, exc.seq, address)
            return
        self._dispatch(request, self._handlers.get(type(request)), address)

    def _dispatch(self, request, entry, address) -> None:
        if entry is None or request.receiver != SLAVE_ID:  # a response, a notification, another slave's PDU
            self.counters["unexpected"] += 1
        elif address == self._answered and request.seq in self._answers:
            self.counters["retransmissions"] += 1
            self.sock.sendto(self._answers[request.seq], address)
        elif self._master is not None and address != self._master and not self._gives_way(request):
            self.counters["foreign"] += 1
            self._send_nack(request.seq, ErrorCode.PDU_NOT_ALLOWED_IN_THIS_STATE, address)
        else:
            self.counters["requests"] += 1
            self._execute(request, entry, address)

    def _gives_way(self, request) -> bool:
        """Another master's STC_register takes the slave when the registered one has been silent for the
        registration timeout (in any state: a master that died while stepping is dropped this way)."""
        silent_s = time.perf_counter() - self._heard_at
        if type(request) is not dcp.Register or silent_s < self.registration_timeout_s:
            return False
        self._drop_registration(silent_s)
        return True

    def _execute(self, request, entry, address) -> None:
        handler, allowed = entry
        then, before = None, self.state
        if allowed is not None and self.state not in allowed:
            response = self._nack(request.seq, ErrorCode.PDU_NOT_ALLOWED_IN_THIS_STATE)
        elif getattr(request, "state", self.state) != self.state:
            response = self._nack(request.seq, ErrorCode.INVALID_STATE_ID)
        else:
            try:
                response, then = handler(request, address)
            except _Refused as refused:
                response = self._nack(request.seq, refused.code)
        if response[0] != _NACK and (address == self._master or self._master is None):  # deregister: its last
            self._keep_answer(address, request.seq, response)
        self.sock.sendto(response, address)
        if self.state != before and response[0] != _NACK:  # announced behind the response, as DCPLib does
            self.sock.sendto(_NTF[self.state], address)
        if then is not None:
            then()

    def _keep_answer(self, address, seq: int, response: bytes) -> None:
        """The response of an acknowledged request, kept for its retransmissions (the last few, one master)."""
        answers = self._answers
        if address != self._answered:
            self._answered = address
            answers.clear()
        answers.pop(seq, None)
        answers[seq] = response
        if len(answers) > _ANSWERS_KEPT:
            del answers[next(iter(answers))]

    def _nack(self, seq: int, code: ErrorCode) -> bytes:
        self.counters["nacks"] += 1
        return dcp.encode(dcp.Nack(seq, SLAVE_ID, code, (seq + 1) & 0xFFFF))

    def _send_nack(self, seq: int, code: ErrorCode, address) -> None:
        self.sock.sendto(self._nack(seq, code), address)

    def _nack_unreadable(self, code: ErrorCode, type_id, seq, address) -> None:
        """A NACK for a request that could not be decoded, when its seq was readable and the registered master
        sent it; anything else unreadable is dropped (never answer strangers with more than they sent)."""
        if seq is not None and type_id is not None and type_id < PduType.RSP_ACK and address == self._master:
            self._send_nack(seq, code, address)

    @staticmethod
    def _ack(request) -> bytes:
        return _ACK.pack(PduType.RSP_ACK, request.seq, SLAVE_ID)

    def _enter(self, state: State) -> None:
        """A transition the slave makes itself: notified to the master."""
        self.state = state
        self.sock.sendto(_NTF[state], self._master)

    def _handler_table(self) -> dict:
        """Request class -> (handler, the states it is allowed in; None: every state)."""
        S = State
        stepping = {S.RUNNING, S.COMPUTED} if self.op_mode == dcp.OpMode.NRT else set()
        return {
            dcp.Register: (self._register, {S.ALIVE}),
            dcp.Deregister: (self._deregister, {S.CONFIGURATION, S.STOPPED, S.ERROR_RESOLVED}),
            dcp.Prepare: (self._prepare, _CONFIGURATION),
            dcp.Configure: (self._configure, {S.PREPARED}),
            dcp.Initialize: (self._initialize, {S.CONFIGURED}),
            dcp.Run: (self._run, {S.CONFIGURED, S.SYNCHRONIZED}),
            _DoStep: (self._do_step, stepping),
            _SendOutputs: (self._send_outputs, {S.INITIALIZED, S.COMPUTED}),
            dcp.Stop: (self._stop, _STOPPABLE),
            dcp.Reset: (self._reset, {S.STOPPED, S.ERROR_RESOLVED}),
            dcp.TimeRes: (self._time_res, _CONFIGURATION),
            dcp.Steps: (self._steps, _CONFIGURATION),
            dcp.ConfigInput: (self._config_input, _CONFIGURATION),
            dcp.ConfigOutput: (self._config_output, _CONFIGURATION),
            dcp.ConfigClear: (self._config_clear, _CONFIGURATION),
            dcp.SourceNetworkInformation: (self._source_network, _CONFIGURATION),
            dcp.TargetNetworkInformation: (self._target_network, _CONFIGURATION),
            dcp.ConfigScope: (self._config_scope, _CONFIGURATION),
            dcp.ConfigParameter: (self._config_parameter, _CONFIGURATION),
            dcp.InfState: (self._inf_state, None),
            dcp.InfError: (self._inf_error, None),
        }

    # -- state changes asked for by the master ----------------------------------------------------------------
    def _register(self, request, address):
        if request.slave_uuid != self._uuid:
            raise _Refused(ErrorCode.INVALID_UUID)
        if request.op_mode != self.op_mode:
            raise _Refused(ErrorCode.INVALID_OP_MODE)
        if request.major != 1:
            raise _Refused(ErrorCode.INVALID_MAJOR_VERSION)
        self._master, self.state, self._error = address, State.CONFIGURATION, ErrorCode.NONE
        self._heard_at = time.perf_counter()
        self._clear_configuration()
        log.info("master %s:%d registered", *address)
        return self._ack(request), None

    def _deregister(self, request, address):
        self._release_master()
        log.info("master %s:%d deregistered", *address)
        return self._ack(request), None

    def _prepare(self, request, address):
        self._check_configuration()
        self.state = State.PREPARING
        return self._ack(request), self._lay_out_data

    def _configure(self, request, address):
        self.state = State.CONFIGURING
        return self._ack(request), self._set_up_slave

    def _initialize(self, request, address):
        self.state = State.INITIALIZING
        return self._ack(request), lambda: self._enter(State.INITIALIZED)

    def _run(self, request, address):
        if request.start_time < 0:
            raise _Refused(ErrorCode.INVALID_START_TIME)
        if self.state == State.CONFIGURED:
            self.state = State.SYNCHRONIZING
            return self._ack(request), self._start_slave
        self.state = State.RUNNING
        if self.op_mode == dcp.OpMode.SRT:
            self._clock = _SlotClock(request.start_time, self._output_period_s)
        return self._ack(request), None

    def _do_step(self, request, address):
        if request.steps < 1:
            raise _Refused(ErrorCode.INVALID_STEPS)
        self.state = State.COMPUTING
        return self._ack(request), lambda: self._compute(request.steps)

    def _send_outputs(self, request, address):
        initial = self.state == State.INITIALIZED
        self.state = State.SENDING_I if initial else State.SENDING_D
        return self._ack(request), lambda: self._send_and_enter(State.CONFIGURED if initial else State.RUNNING)

    def _stop(self, request, address):
        self.state, self._clock = State.STOPPING, None
        return self._ack(request), self._stop_slave

    def _reset(self, request, address):
        self.state = State.CONFIGURATION
        return self._ack(request), None

    def _inf_state(self, request, address):
        return dcp.encode(dcp.StateAck(request.seq, SLAVE_ID, self.state)), None

    def _inf_error(self, request, address):
        return dcp.encode(dcp.ErrorAck(request.seq, SLAVE_ID, self._error)), None

    # -- configuration ----------------------------------------------------------------------------------------
    def _clear_configuration(self) -> None:
        resolutions = self.description.time_resolutions
        self._time_resolution = resolutions[0] if len(resolutions) == 1 else None  # DCP: the description's default
        self._steps_of = {}
        self._inputs_at, self._outputs_at = {}, {}
        self._input_id = self._output_id = self._target = None

    def _time_res(self, request, address):
        if request.numerator < 1 or request.denominator < 1:
            raise _Refused(ErrorCode.INVALID_TIME_RESOLUTION)
        self._time_resolution = (request.numerator, request.denominator)
        return self._ack(request), None

    def _steps(self, request, address):
        if request.steps < 1:
            raise _Refused(ErrorCode.INVALID_STEPS)
        self._steps_of[request.data_id] = request.steps
        return self._ack(request), None

    def _config_input(self, request, address):
        index = self._input_index_of.get(request.target_vr)
        if index is None:
            raise _Refused(ErrorCode.INVALID_VALUE_REFERENCE)
        if request.source_data_type != dcp.DataType.FLOAT64:
            raise _Refused(ErrorCode.INVALID_SOURCE_DATA_TYPE)
        self._input_id = self._one_data_id(self._input_id, request.data_id)
        self._inputs_at[request.pos] = index
        return self._ack(request), None

    def _config_output(self, request, address):
        index = self._output_index_of.get(request.source_vr)
        if index is None:
            raise _Refused(ErrorCode.INVALID_VALUE_REFERENCE)
        self._output_id = self._one_data_id(self._output_id, request.data_id)
        self._outputs_at[request.pos] = index
        return self._ack(request), None

    @staticmethod
    def _one_data_id(current, data_id: int) -> int:
        """The slave takes one Data PDU each way: a second data id is refused."""
        if current is not None and data_id != current:
            raise _Refused(ErrorCode.INVALID_PAYLOAD)
        return data_id

    def _config_clear(self, request, address):
        self._clear_configuration()
        return self._ack(request), None

    def _source_network(self, request, address):
        """Inputs arrive on the control socket: the port must be the slave's own."""
        self._require_udp(request)
        if request.port != self.port:
            raise _Refused(ErrorCode.INVALID_NETWORK_INFORMATION)
        return self._ack(request), None

    def _target_network(self, request, address):
        """Outputs go to the registered master's host only (never to a third address)."""
        self._require_udp(request)
        if request.ip != self._master[0] or not 0 < request.port < 65536:
            raise _Refused(ErrorCode.INVALID_NETWORK_INFORMATION)
        self._target = (request.ip, request.port)
        return self._ack(request), None

    @staticmethod
    def _require_udp(request) -> None:
        if request.transport_protocol != dcp.TransportProtocol.UDP_IPV4:
            raise _Refused(ErrorCode.NOT_SUPPORTED_TRANSPORT_PROTOCOL)

    def _config_scope(self, request, address):
        return self._ack(request), None  # the slave sends its outputs in every scope

    def _config_parameter(self, request, address):
        raise _Refused(ErrorCode.NOT_SUPPORTED_PDU)  # the served wheel's parameters are informative only

    def _check_configuration(self) -> None:
        """At STC_prepare: what the data layout needs, or a NACK naming what is missing."""
        if self._time_resolution is None:
            raise _Refused(ErrorCode.INCOMPLETE_CONFIG_TIME_RESOLUTION)
        if sorted(self._inputs_at) != list(range(len(self._inputs_at))):
            raise _Refused(ErrorCode.INCOMPLETE_CONFIG_GAP_INPUT_POS)
        if sorted(self._outputs_at) != list(range(len(self._outputs_at))):
            raise _Refused(ErrorCode.INCOMPLETE_CONFIG_GAP_OUTPUT_POS)
        if self._outputs_at and self._output_id not in self._steps_of:
            raise _Refused(ErrorCode.INCOMPLETE_CONFIG_STEPS)
        if self.op_mode == dcp.OpMode.SRT and not self._outputs_at:
            raise _Refused(ErrorCode.INCOMPLETE_CONFIGURATION)
        if max(len(self._inputs_at), len(self._outputs_at)) * 8 + dcp.DATA_HEADER.size > self._max_pdu_bytes:
            raise _Refused(ErrorCode.NOT_SUPPORTED_PDU_SIZE)

    # -- the slave and its data -------------------------------------------------------------------------------
    def _make_step_input(self) -> None:
        """One float64 array of every canonical input; the StepInput's state and plane are views of it."""
        self._inputs = self._start_inputs.copy()  # a valid state until the first input arrives
        values = self._inputs
        state = WheelState(self.wheel.wheel_id, 0.0, values[1:4], values[4:13].reshape(3, 3), values[13:16],
                           values[16:19])
        plane = ContactPlane(values[_PLANE]) if self.info.terrain == CONTACT_PLANE else None
        self._step_input = StepInput(0.0, 0.0, state, plane)
        self._outputs = np.zeros(WRENCH_SIZE + len(self.info.diagnostics))

    def _lay_out_data(self) -> None:
        """PREPARING: the positions of the Data payloads and their buffers, made once for the session."""
        positions = self._inputs_at
        self._input_index = np.array([positions[pos] for pos in range(len(positions))], dtype=np.intp)
        needed = range(1, _STATE_END if self.info.terrain == NO_TERRAIN else len(INPUTS))
        unset = [INPUTS[i] for i in needed if i not in positions.values()]
        if unset:
            log.info("inputs not configured keep their start values: %s", ", ".join(unset))
        self._input_bytes = dcp.DATA_HEADER.size + 8 * len(positions)
        self._input_payload = np.frombuffer(self._buffer, "<f8", len(positions), dcp.DATA_HEADER.size)
        self._time_mapped = 0 in self._input_index
        self._output_index = np.array([self._outputs_at[pos] for pos in range(len(self._outputs_at))], dtype=np.intp)
        self._output_datagram = bytearray(dcp.DATA_HEADER.size + 8 * len(self._output_index))
        self._output_payload = np.frombuffer(self._output_datagram, "<f8", offset=dcp.DATA_HEADER.size)
        numerator, denominator = self._time_resolution
        self._resolution_s = numerator / denominator
        self._output_period_s = self._steps_of.get(self._output_id, 1) * numerator / denominator
        self._enter(State.PREPARED)

    def _set_up_slave(self) -> None:
        """CONFIGURING: a fresh slave set up with the served wheel and soil."""
        self._slave = self._spare or self._new_slave()
        self._spare = None
        self._output_seq, self._fresh_input = 0, False
        self._inputs[:] = self._start_inputs
        self._input_sequence = dcp.DataSequence(self.counters)  # the session's master numbers its inputs from 0
        self._ticks, self._error = 0, ErrorCode.NONE
        if self._slave_call("setup", self.wheel, self.soil):
            self._enter(State.CONFIGURED)

    def _start_slave(self) -> None:
        if self._slave_call("start", 0.0):
            self._enter(State.SYNCHRONIZED)

    def _stop_slave(self) -> None:
        self._end_slave()
        self._enter(State.STOPPED)

    def _end_slave(self) -> None:
        slave, self._slave = self._slave, None
        if slave is not None:
            try:
                slave.end()
            except Exception as exc:  # the session is over either way; say why it did not end cleanly
                log.warning("served slave's end() failed: %s: %s", type(exc).__name__, exc)

    def _slave_call(self, name: str, *args) -> bool:
        """Calls the slave; a failure moves the session to ERROR_RESOLVED (via ERROR_HANDLING) and is logged."""
        try:
            getattr(self._slave, name)(*args)
            return True
        except Exception as exc:
            self._fail(f"{name}()", exc)
            return False

    def _fail(self, during: str, exc: Exception) -> None:
        self.counters["slave_errors"] += 1
        self.last_error = f"served slave's {during} failed: {type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}"
        log.error("%s", self.last_error)
        self._error, self._clock = ErrorCode.PROTOCOL_ERROR_GENERIC, None
        self._enter(State.ERROR_HANDLING)
        self._end_slave()
        self._enter(State.ERROR_RESOLVED)

    def _compute(self, steps: int) -> None:
        """COMPUTING: one slave step of ``steps`` time resolutions from the latest inputs."""
        t_s = float(self._inputs[0]) if self._time_mapped else self._ticks * self._resolution_s
        if self._step(t_s, steps * self._resolution_s):
            self._ticks += steps
            self._enter(State.COMPUTED)

    def _step(self, t_s: float, step_s: float) -> bool:
        if not self._fresh_input:
            self.counters["missing_inputs"] += 1
        self._fresh_input = False
        step = self._step_input
        step.t_s = step.state.time_s = t_s
        step.step_s = step_s
        try:
            result = self._slave.do_step(step)
            outputs = self._outputs
            outputs[0:3] = result.wrench.force_N
            outputs[3:6] = result.wrench.torque_Nm
            outputs[WRENCH_SIZE:] = result.diagnostics
        except Exception as exc:
            self._fail(f"do_step() at t={t_s:.6g} s", exc)
            return False
        return True

    def _send_and_enter(self, state: State) -> None:
        self._send_data()
        self._enter(state)

    def _send_data(self) -> None:
        datagram = self._output_datagram
        dcp.DATA_HEADER.pack_into(datagram, 0, PduType.DAT_INPUT_OUTPUT, self._output_seq, self._output_id or 0)
        np.take(self._outputs, self._output_index, out=self._output_payload)
        self.sock.sendto(datagram, self._target or self._master)
        self._output_seq = (self._output_seq + 1) & 0xFFFF
        self.counters["data_out"] += 1

    def _real_time_step(self) -> None:
        """SRT: the due slot's step from the latest inputs, its outputs sent; slots already past are skipped."""
        clock = self._clock
        skipped = clock.catch_up(time.perf_counter())
        self.counters["late_slots"] += skipped
        if self._step(clock.slot * self._output_period_s, self._output_period_s):
            self._send_data()
            clock.advance()


class _SlotClock:
    """SRT time: slot n starts at start + n * period on perf_counter (an integer count, never accumulated)."""

    def __init__(self, start_time_unix_s: int, period_s: float):
        delay_s = max(0.0, start_time_unix_s - time.time()) if start_time_unix_s else 0.0
        self.start_s, self.period_s, self.slot = time.perf_counter() + delay_s, period_s, 0
        self.due_s = self.start_s

    def catch_up(self, now_s: float) -> int:
        """Move to the latest slot that has begun; the number of slots skipped."""
        latest = int((now_s - self.start_s) / self.period_s)
        skipped = max(0, latest - self.slot)
        self.slot += skipped
        return skipped

    def advance(self) -> None:
        self.slot += 1
        self.due_s = self.start_s + self.slot * self.period_s


# -- construction checks --------------------------------------------------------------------------------------
def _start_inputs(description, input_index_of) -> np.ndarray:
    """The server's input array at the description's start values (an input the master does not configure
    keeps its start; DCP's rule); the rotation is the identity where the description gives none."""
    values = np.zeros(len(INPUTS))
    values[4:13] = np.eye(3).reshape(9)
    for variable in description.variables:
        index = input_index_of.get(variable.value_reference)
        if index is not None and variable.start is not None:
            values[index] = variable.start
    return values


def _first_and_factory(slave):
    """The first session's slave and how to make the next ones."""
    if isinstance(slave, ContactSlave):
        template = copy.deepcopy(slave)
        return slave, lambda: copy.deepcopy(template)
    first = slave()
    if not isinstance(first, ContactSlave):
        raise TypeError(f"the slave factory returned {type(first).__name__}, not a ContactSlave")
    return first, slave


def _refuse_terrain_window(info) -> None:
    if info.terrain == TERRAIN_WINDOW or info.deforms_terrain:
        raise ConfigError("contact", "a deforming slave (terrain window) cannot be served over DCP: it needs the "
                                     "shared terrain, which stays with the master")


def _op_mode(name: str) -> dcp.OpMode:
    if name not in ("NRT", "SRT"):
        raise ConfigError("op_mode", f"unknown operating mode {name!r}; expected NRT or SRT")
    return dcp.OpMode[name]


def _address_filter(host: str, allow):
    """The test a sender's IP must pass: in ``allow``, or (no allow-list) a loopback address; a non-loopback
    bind without an allow-list is refused."""
    try:
        bound = ipaddress.IPv4Address(host)
        allowed = None if allow is None else frozenset(str(ipaddress.IPv4Address(ip)) for ip in allow)
    except ipaddress.AddressValueError as exc:
        raise ConfigError("host", f"not an IPv4 address: {exc}") from None
    if not bound.is_loopback and not allowed:
        raise ConfigError("host", f"serving on {host} (not loopback) needs an allow-list of the master addresses "
                                  f"(allow / --allow IP)")
    if allowed is None:
        return lambda ip: ip.startswith("127.")
    return allowed.__contains__


def _bound_socket(host: str, port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise ConfigError("port", f"cannot bind {host}:{port}: {exc.strerror or exc}") from None
    sock.setblocking(False)
    return sock


def _variable_indices(description, info) -> tuple[dict, dict]:
    """value reference -> index into the server's input / output arrays, from the variables' names."""
    outputs = (*WRENCH_OUTPUTS, *info.diagnostic_names)
    tables = {"input": {name: i for i, name in enumerate(INPUTS)}, "output": {n: i for i, n in enumerate(outputs)}}
    found = {"input": {}, "output": {}}
    for variable in description.variables:
        table = tables.get(variable.causality)
        if table is None:
            continue
        if variable.name not in table:
            raise ConfigError("description", f"{variable.causality} {variable.name!r} (value reference "
                                             f"{variable.value_reference}) is not one the served slave has; "
                                             f"expected one of {', '.join(table)}")
        found[variable.causality][variable.value_reference] = table[variable.name]
    return found["input"], found["output"]
