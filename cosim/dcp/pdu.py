"""DCP 1.0 PDUs: the protocol's constants, one frozen dataclass per PDU type used here, `encode` / strict `decode`,
and a dataclass-free fast path for the per-step Data PDU.

Wire format: as DCPLib, the Modelica Association's implementation, puts it on the wire (its
`include/core/dcp/model/pdu/*.hpp` and `model/constant/*.hpp`; interoperability with it is tested): every field
little-endian, no padding; the type id is the first byte. Over UDP/IPv4
one datagram is exactly one PDU: DCPLib keeps a 4-byte length indicator in front of its PDU buffers
(`PDU_LENGTH_INDICATOR_SIZE`, its field offsets count from after it), but its UDP socket sends
`serializePdu()` = the buffer after those 4 bytes, `getPduSize()` long, and receives into the buffer at +4: the
prefix is never on the wire over UDP. (Its UDP sockets receive into a 1024-byte buffer: a DCPLib peer takes
datagrams of at most 1024 bytes, whatever maxPduSize says.)

Layouts (byte offsets; S = pdu_seq_id u16, R = receiver u8, St = state_id u8):
- STC_deregister/prepare/configure/initialize/send_outputs/stop/reset: type, S@1, R@3, St@4 (5 bytes);
  STC_register: + slave_uuid 16 bytes @5, op_mode u8 @21, major_version u8 @22, minor_version u8 @23 (24);
  STC_run: + start_time i64 @5 (13); STC_do_step: + steps u32 @5 (9).
- CFG_time_res: S, R, numerator u32 @4, denominator u32 @8 (12). CFG_steps: S, R, steps u32 @4, data_id u16 @8
  (10). CFG_input: S, R, data_id u16 @4, pos u16 @6, target_vr u64 @8, source_data_type u8 @16 (17).
  CFG_output: S, R, data_id @4, pos @6, source_vr u64 @8 (16). CFG_clear, INF_state, INF_error: S, R (4).
  CFG_target/source_network_information: S, R, data_id @4, transport_protocol u8 @6, then for UDP_IPv4 and
  TCP_IPv4 port u16 @7, ip_address u32 @9 (13; the address as the integer a.b.c.d = a<<24|b<<16|c<<8|d,
  stored little-endian like every field, so 127.0.0.1 is `01 00 00 7f`). CFG_scope: S, R, data_id @4,
  scope u8 @6 (7). CFG_parameter: S, R, parameter_vr u64 @4, source_data_type u8 @12, configuration @13 (>= 13).
- RSP_ack: resp_seq_id u16 @1, sender u8 @3 (4); RSP_nack: + exp_seq_id u16 @4, error_code u16 @6 (8);
  RSP_state_ack: + state_id @4 (5); RSP_error_ack: + error_code u16 @4 (6) (DCPLib's `DcpPduRspAck.hpp` and the
  classes deriving from it; its Wireshark dissector agrees for RSP_ack, RSP_state_ack and RSP_error_ack and
  misplaces RSP_nack's sender and exp_seq_id: the headers are what DCPLib sends). NTF_state_changed: sender @1,
  state_id @2 (3). DAT_input_output: S @1, data_id u16 @3, payload @5 (>= 5).
- slave_uuid: the 16 bytes in the order the UUID's text writes them (`uuid.UUID(text).bytes`).
The remaining types DCP defines (CFG_tunable_parameter, CFG_param_network_information, CFG_logging, INF_log,
RSP_log_ack, NTF_log, DAT_parameter) are not used here: `decode` answers them with NOT_SUPPORTED_PDU.
"""
from __future__ import annotations

import ipaddress
import operator
import struct
from dataclasses import dataclass
from enum import IntEnum

MAX_DATAGRAM_BYTES = 65507  # the largest UDP/IPv4 payload


class PduType(IntEnum):
    STC_REGISTER = 0x01
    STC_DEREGISTER = 0x02
    STC_PREPARE = 0x03
    STC_CONFIGURE = 0x04
    STC_INITIALIZE = 0x05
    STC_RUN = 0x06
    STC_DO_STEP = 0x07
    STC_SEND_OUTPUTS = 0x08
    STC_STOP = 0x09
    STC_RESET = 0x0A
    CFG_TIME_RES = 0x20
    CFG_STEPS = 0x21
    CFG_INPUT = 0x22
    CFG_OUTPUT = 0x23
    CFG_CLEAR = 0x24
    CFG_TARGET_NETWORK_INFORMATION = 0x25
    CFG_SOURCE_NETWORK_INFORMATION = 0x26
    CFG_PARAMETER = 0x27
    CFG_TUNABLE_PARAMETER = 0x28
    CFG_PARAM_NETWORK_INFORMATION = 0x29
    CFG_LOGGING = 0x2A
    CFG_SCOPE = 0x2B
    INF_STATE = 0x80
    INF_ERROR = 0x81
    INF_LOG = 0x82
    RSP_ACK = 0xB0
    RSP_NACK = 0xB1
    RSP_STATE_ACK = 0xB2
    RSP_ERROR_ACK = 0xB3
    RSP_LOG_ACK = 0xB4
    NTF_STATE_CHANGED = 0xE0
    NTF_LOG = 0xE1
    DAT_INPUT_OUTPUT = 0xF0
    DAT_PARAMETER = 0xF1


class State(IntEnum):
    ALIVE = 0
    CONFIGURATION = 1
    PREPARING = 2
    PREPARED = 3
    CONFIGURING = 4
    CONFIGURED = 5
    INITIALIZING = 6
    INITIALIZED = 7
    SENDING_I = 8
    SYNCHRONIZING = 9
    SYNCHRONIZED = 10
    RUNNING = 11
    COMPUTING = 12
    COMPUTED = 13
    SENDING_D = 14
    STOPPING = 15
    STOPPED = 16
    ERROR_HANDLING = 17
    ERROR_RESOLVED = 18


class OpMode(IntEnum):
    HRT = 0
    SRT = 1
    NRT = 2


class DataType(IntEnum):
    UINT8 = 0
    UINT16 = 1
    UINT32 = 2
    UINT64 = 3
    INT8 = 4
    INT16 = 5
    INT32 = 6
    INT64 = 7
    FLOAT32 = 8
    FLOAT64 = 9
    STRING = 10
    BINARY = 11


class TransportProtocol(IntEnum):
    UDP_IPV4 = 0
    RFCOMM_BLUETOOTH = 1
    CAN_BASED = 2
    USB = 3
    TCP_IPV4 = 4


class Scope(IntEnum):
    INITIALIZATION_RUN_NON_REAL_TIME = 0
    INITIALIZATION = 1
    RUN_NON_REAL_TIME = 2


class ErrorCode(IntEnum):
    """DCP error codes (u16). DCPLib prefixes the 0x100x ones after GENERIC with PROTOCOL_ERROR_."""
    NONE = 0
    PROTOCOL_ERROR_GENERIC = 0x1001
    HEARTBEAT_MISSED = 0x1002
    PDU_NOT_ALLOWED_IN_THIS_STATE = 0x1003
    PROPERTY_VIOLATED = 0x1004
    STATE_TRANSITION_IN_PROGRESS = 0x1005
    INVALID_LENGTH = 0x2001
    INVALID_LOG_CATEGORY = 0x2002
    INVALID_LOG_LEVEL = 0x2003
    INVALID_LOG_MODE = 0x2004
    INVALID_MAJOR_VERSION = 0x2005
    INVALID_MINOR_VERSION = 0x2006
    INVALID_NETWORK_INFORMATION = 0x2007
    INVALID_OP_MODE = 0x2008
    INVALID_PAYLOAD = 0x2009
    INVALID_SCOPE = 0x200A
    INVALID_SOURCE_DATA_TYPE = 0x200B
    INVALID_START_TIME = 0x200C
    INVALID_STATE_ID = 0x200D
    INVALID_STEPS = 0x200E
    INVALID_TIME_RESOLUTION = 0x200F
    INVALID_TRANSPORT_PROTOCOL = 0x2010
    INVALID_UUID = 0x2011
    INVALID_VALUE_REFERENCE = 0x2012
    INVALID_SEQUENCE_ID = 0x2013
    INCOMPLETE_CONFIG_GAP_INPUT_POS = 0x3001
    INCOMPLETE_CONFIG_GAP_OUTPUT_POS = 0x3002
    INCOMPLETE_CONFIG_GAP_TUNABLE_POS = 0x3003
    INCOMPLETE_CONFIG_NW_INFO_INPUT = 0x3004
    INCOMPLETE_CONFIG_NW_INFO_OUTPUT = 0x3005
    INCOMPLETE_CONFIG_NW_INFO_TUNABLE = 0x3006
    INCOMPLETE_CONFIG_SCOPE = 0x3007
    INCOMPLETE_CONFIG_STEPS = 0x3008
    INCOMPLETE_CONFIG_TIME_RESOLUTION = 0x3009
    INCOMPLETE_CONFIGURATION = 0x300A
    NOT_SUPPORTED_LOG_ON_NOTIFICATION = 0x4001
    NOT_SUPPORTED_LOG_ON_REQUEST = 0x4002
    NOT_SUPPORTED_VARIABLE_STEPS = 0x4003
    NOT_SUPPORTED_TRANSPORT_PROTOCOL = 0x4004  # DCPLib writes 04004, an octal literal (0x804): a slip
    NOT_SUPPORTED_PDU = 0x4005
    NOT_SUPPORTED_PDU_SIZE = 0x4006


class PduError(ValueError):
    """A datagram that is not a valid PDU. `code` is the DCP error to answer with; `type_id` and `seq` (the
    pdu_seq_id of a request or Data PDU) are set when the datagram was long enough to read them, else None."""

    def __init__(self, code: ErrorCode, message: str, type_id: int | None = None, seq: int | None = None):
        super().__init__(message)
        self.code, self.type_id, self.seq = code, type_id, seq


# --- the PDUs ----------------------------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Register:
    seq: int
    receiver: int
    state: State
    slave_uuid: bytes
    op_mode: OpMode
    major: int = 1
    minor: int = 0


@dataclass(frozen=True, slots=True)
class _StateTransition:
    seq: int
    receiver: int
    state: State


@dataclass(frozen=True, slots=True)
class Deregister(_StateTransition):
    pass


@dataclass(frozen=True, slots=True)
class Prepare(_StateTransition):
    pass


@dataclass(frozen=True, slots=True)
class Configure(_StateTransition):
    pass


@dataclass(frozen=True, slots=True)
class Initialize(_StateTransition):
    pass


@dataclass(frozen=True, slots=True)
class SendOutputs(_StateTransition):
    pass


@dataclass(frozen=True, slots=True)
class Stop(_StateTransition):
    pass


@dataclass(frozen=True, slots=True)
class Reset(_StateTransition):
    pass


@dataclass(frozen=True, slots=True)
class Run:
    seq: int
    receiver: int
    state: State
    start_time: int


@dataclass(frozen=True, slots=True)
class DoStep:
    seq: int
    receiver: int
    state: State
    steps: int


@dataclass(frozen=True, slots=True)
class TimeRes:
    seq: int
    receiver: int
    numerator: int
    denominator: int


@dataclass(frozen=True, slots=True)
class Steps:
    seq: int
    receiver: int
    data_id: int
    steps: int


@dataclass(frozen=True, slots=True)
class ConfigInput:
    seq: int
    receiver: int
    data_id: int
    pos: int
    target_vr: int
    source_data_type: DataType


@dataclass(frozen=True, slots=True)
class ConfigOutput:
    seq: int
    receiver: int
    data_id: int
    pos: int
    source_vr: int


@dataclass(frozen=True, slots=True)
class ConfigClear:
    seq: int
    receiver: int


@dataclass(frozen=True, slots=True)
class _NetworkInformation:
    seq: int
    receiver: int
    data_id: int
    transport_protocol: TransportProtocol
    port: int
    ip: str


@dataclass(frozen=True, slots=True)
class TargetNetworkInformation(_NetworkInformation):
    pass


@dataclass(frozen=True, slots=True)
class SourceNetworkInformation(_NetworkInformation):
    pass


@dataclass(frozen=True, slots=True)
class ConfigScope:
    seq: int
    receiver: int
    data_id: int
    scope: Scope


@dataclass(frozen=True, slots=True)
class ConfigParameter:
    seq: int
    receiver: int
    parameter_vr: int
    source_data_type: DataType
    configuration: bytes


@dataclass(frozen=True, slots=True)
class InfState:
    seq: int
    receiver: int


@dataclass(frozen=True, slots=True)
class InfError:
    seq: int
    receiver: int


@dataclass(frozen=True, slots=True)
class Ack:
    resp_seq: int
    sender: int


@dataclass(frozen=True, slots=True)
class Nack:
    """`exp_seq` (exp_seq_id, the sequence id the slave expects next) is in DCP 1.0's RSP_nack; the design's
    three fields come first so that Nack(resp_seq, sender, error_code) reads as planned."""
    resp_seq: int
    sender: int
    error_code: ErrorCode
    exp_seq: int = 0


@dataclass(frozen=True, slots=True)
class StateAck:
    resp_seq: int
    sender: int
    state: State


@dataclass(frozen=True, slots=True)
class ErrorAck:
    resp_seq: int
    sender: int
    error_code: ErrorCode


@dataclass(frozen=True, slots=True)
class StateChanged:
    sender: int
    state: State


@dataclass(frozen=True, slots=True)
class Data:
    seq: int
    data_id: int
    payload: bytes


# --- layouts -----------------------------------------------------------------------------------------------------

def _enum_field(enum: type[IntEnum], code: ErrorCode):
    members = enum._value2member_map_  # a dict lookup: several times faster than enum(value)

    def convert(value: int):
        member = members.get(value)
        if member is None:
            raise PduError(code, f"{enum.__name__} {value} is not defined by DCP 1.0")
        return member
    return convert


def _error_code(value: int):
    # a NACK with a code newer than DCP 1.0 is still a NACK: keep the number
    return ErrorCode._value2member_map_.get(value, value)


def _ip_from_wire(value: int) -> str:
    return str(ipaddress.IPv4Address(value))


def _ip_to_wire(ip: str) -> int:
    return int(ipaddress.IPv4Address(ip))


def _uuid_bytes(value) -> bytes:
    value = bytes(value)
    if len(value) != 16:
        raise ValueError(f"slave_uuid must be 16 bytes, got {len(value)}")
    return value


def _same(value):
    return value


_CONVERT_ON_DECODE = {
    "state": _enum_field(State, ErrorCode.INVALID_STATE_ID),
    "op_mode": _enum_field(OpMode, ErrorCode.INVALID_OP_MODE),
    "source_data_type": _enum_field(DataType, ErrorCode.INVALID_SOURCE_DATA_TYPE),
    "scope": _enum_field(Scope, ErrorCode.INVALID_SCOPE),
    "transport_protocol": _enum_field(TransportProtocol, ErrorCode.INVALID_TRANSPORT_PROTOCOL),
    "error_code": _error_code,
    "ip": _ip_from_wire,
}
_CONVERT_ON_ENCODE = {"ip": _ip_to_wire, "slave_uuid": _uuid_bytes}


@dataclass(frozen=True)
class _Layout:
    type_id: PduType
    cls: type
    struct: struct.Struct  # type id first, then the fields named in `wire_fields`
    wire_fields: tuple[str, ...]
    tail: str | None = None  # the variable-length bytes field after the fixed part


_STC = "<BHBB"
_LAYOUTS = (
    _Layout(PduType.STC_REGISTER, Register, struct.Struct("<BHBB16sBBB"),
            ("seq", "receiver", "state", "slave_uuid", "op_mode", "major", "minor")),
    *(_Layout(type_id, cls, struct.Struct(_STC), ("seq", "receiver", "state")) for type_id, cls in (
        (PduType.STC_DEREGISTER, Deregister), (PduType.STC_PREPARE, Prepare), (PduType.STC_CONFIGURE, Configure),
        (PduType.STC_INITIALIZE, Initialize), (PduType.STC_SEND_OUTPUTS, SendOutputs), (PduType.STC_STOP, Stop),
        (PduType.STC_RESET, Reset))),
    _Layout(PduType.STC_RUN, Run, struct.Struct(_STC + "q"), ("seq", "receiver", "state", "start_time")),
    _Layout(PduType.STC_DO_STEP, DoStep, struct.Struct(_STC + "I"), ("seq", "receiver", "state", "steps")),
    _Layout(PduType.CFG_TIME_RES, TimeRes, struct.Struct("<BHBII"), ("seq", "receiver", "numerator", "denominator")),
    _Layout(PduType.CFG_STEPS, Steps, struct.Struct("<BHBIH"), ("seq", "receiver", "steps", "data_id")),
    _Layout(PduType.CFG_INPUT, ConfigInput, struct.Struct("<BHBHHQB"),
            ("seq", "receiver", "data_id", "pos", "target_vr", "source_data_type")),
    _Layout(PduType.CFG_OUTPUT, ConfigOutput, struct.Struct("<BHBHHQ"),
            ("seq", "receiver", "data_id", "pos", "source_vr")),
    _Layout(PduType.CFG_CLEAR, ConfigClear, struct.Struct("<BHB"), ("seq", "receiver")),
    *(_Layout(type_id, cls, struct.Struct("<BHBHBHI"),
              ("seq", "receiver", "data_id", "transport_protocol", "port", "ip")) for type_id, cls in (
        (PduType.CFG_TARGET_NETWORK_INFORMATION, TargetNetworkInformation),
        (PduType.CFG_SOURCE_NETWORK_INFORMATION, SourceNetworkInformation))),
    _Layout(PduType.CFG_PARAMETER, ConfigParameter, struct.Struct("<BHBQB"),
            ("seq", "receiver", "parameter_vr", "source_data_type"), tail="configuration"),
    _Layout(PduType.CFG_SCOPE, ConfigScope, struct.Struct("<BHBHB"), ("seq", "receiver", "data_id", "scope")),
    _Layout(PduType.INF_STATE, InfState, struct.Struct("<BHB"), ("seq", "receiver")),
    _Layout(PduType.INF_ERROR, InfError, struct.Struct("<BHB"), ("seq", "receiver")),
    _Layout(PduType.RSP_ACK, Ack, struct.Struct("<BHB"), ("resp_seq", "sender")),
    _Layout(PduType.RSP_NACK, Nack, struct.Struct("<BHBHH"), ("resp_seq", "sender", "exp_seq", "error_code")),
    _Layout(PduType.RSP_STATE_ACK, StateAck, struct.Struct("<BHBB"), ("resp_seq", "sender", "state")),
    _Layout(PduType.RSP_ERROR_ACK, ErrorAck, struct.Struct("<BHBH"), ("resp_seq", "sender", "error_code")),
    _Layout(PduType.NTF_STATE_CHANGED, StateChanged, struct.Struct("<BBB"), ("sender", "state")),
)
_BY_TYPE_ID = {layout.type_id: layout for layout in _LAYOUTS}
_BY_CLASS = {layout.cls: layout for layout in _LAYOUTS}
_DECODERS = {layout.type_id: tuple((name, _CONVERT_ON_DECODE.get(name, _same)) for name in layout.wire_fields)
             for layout in _LAYOUTS}
_NETWORK_INFORMATION = (PduType.CFG_TARGET_NETWORK_INFORMATION, PduType.CFG_SOURCE_NETWORK_INFORMATION)
_IPV4_TRANSPORTS = (TransportProtocol.UDP_IPV4, TransportProtocol.TCP_IPV4)
# type ids whose second field is a pdu_seq_id (requests and data): a malformed one can still be answered by seq
_SEQ_FIRST = frozenset(t for t in PduType if t < 0xB0 or t >= 0xF0)


# --- hot path: Data without a dataclass --------------------------------------------------------------------------

DATA_HEADER = struct.Struct("<BHH")  # type id, pdu_seq_id, data_id; the payload follows
_DAT = PduType.DAT_INPUT_OUTPUT.value


def data_header(datagram) -> tuple[int, int] | None:
    """(seq, data_id) of a DAT_input_output datagram, else None (then `decode` says what it is)."""
    if not 5 <= len(datagram) <= MAX_DATAGRAM_BYTES or datagram[0] != _DAT:
        return None
    _, seq, data_id = DATA_HEADER.unpack_from(datagram)
    return seq, data_id


def seq_after(last: int, new: int) -> int:
    """How many u16 sequence ids `new` comes after `last`, in -32768..32767: 1 = the next one, n > 1 = n - 1
    lost in between, <= 0 = a duplicate or an older one."""
    return ((new - last + 0x8000) & 0xFFFF) - 0x8000


SEQUENCE_COUNTS = ("lost", "duplicated", "reordered")


class DataSequence:
    """The receiving end of one data id's Data PDUs (numbered 0, 1, .. mod 2**16): the newest seq, and which older
    ones were seen (duplicates) or not (reordered); a seq after the newest by n > 1 counts n - 1 lost. The counts
    go into ``counts`` (a dict with the SEQUENCE_COUNTS keys, e.g. a server's counters; by default its own)."""

    __slots__ = ("last", "seen", "counts")

    def __init__(self, counts: dict | None = None):
        self.last = 0xFFFF  # the first PDU, seq 0, is next
        self.seen = bytearray(0x10000)
        self.counts = dict.fromkeys(SEQUENCE_COUNTS, 0) if counts is None else counts

    def accept(self, seq: int) -> bool:
        """True for a newer seq (then the newest); False for a duplicate or an older one (counted)."""
        after = seq_after(self.last, seq)
        if after >= 1:
            if after > 1:
                self.counts["lost"] += after - 1
            seen, last = self.seen, self.last
            for k in range(1, after + 1):  # marks half the ring ahead would be left from its previous lap
                seen[(last + k + 0x8000) & 0xFFFF] = 0
            seen[seq] = 1
            self.last = seq
            return True
        if self.seen[seq]:
            self.counts["duplicated"] += 1
        else:
            self.seen[seq] = 1
            self.counts["reordered"] += 1
        return False

    @property
    def lost(self) -> int:
        return self.counts["lost"]

    @property
    def duplicated(self) -> int:
        return self.counts["duplicated"]

    @property
    def reordered(self) -> int:
        return self.counts["reordered"]


# --- encode / decode ---------------------------------------------------------------------------------------------

def encode(pdu) -> bytes:
    """The datagram of `pdu`; ValueError if a field does not fit its wire type. Enum fields are written as given,
    unchecked (a test can build an invalid PDU this way; `decode` is the strict side)."""
    layout = _BY_CLASS.get(type(pdu))
    if layout is None and type(pdu) is not Data:
        raise TypeError(f"not a DCP PDU: {pdu!r}")
    try:
        datagram = _encode_fixed(pdu, layout) if layout else (
            DATA_HEADER.pack(_DAT, pdu.seq, pdu.data_id) + bytes(pdu.payload))
    except (struct.error, TypeError) as exc:
        raise ValueError(f"cannot encode {type(pdu).__name__}: {exc}") from None
    if len(datagram) > MAX_DATAGRAM_BYTES:
        raise ValueError(f"{type(pdu).__name__}: {len(datagram)} bytes exceed one UDP datagram "
                         f"({MAX_DATAGRAM_BYTES})")
    return datagram


def _encode_fixed(pdu, layout: _Layout) -> bytes:
    values = [_CONVERT_ON_ENCODE.get(name, operator.index)(getattr(pdu, name)) for name in layout.wire_fields]
    fixed = layout.struct.pack(layout.type_id, *values)
    return fixed + bytes(getattr(pdu, layout.tail)) if layout.tail else fixed


def decode(datagram):
    """The PDU in `datagram` (bytes-like); PduError (and nothing else) if it is not exactly one valid PDU."""
    size = len(datagram)
    if size > MAX_DATAGRAM_BYTES:
        raise PduError(ErrorCode.NOT_SUPPORTED_PDU_SIZE, f"datagram of {size} bytes exceeds {MAX_DATAGRAM_BYTES}")
    if size == 0:
        raise PduError(ErrorCode.INVALID_LENGTH, "empty datagram")
    type_id = datagram[0]
    try:
        return _decode_typed(datagram, type_id)
    except PduError as exc:
        seq = int.from_bytes(datagram[1:3], "little") if size >= 3 and type_id in _SEQ_FIRST else None
        name = PduType(type_id).name if type_id in PduType._value2member_map_ else f"PDU type 0x{type_id:02x}"
        raise PduError(exc.code, f"{name}: {exc}", type_id, seq) from None


def _decode_typed(datagram, type_id: int):
    if type_id == _DAT:
        if len(datagram) < DATA_HEADER.size:
            raise _length_error(datagram, DATA_HEADER.size, at_least=True)
        _, seq, data_id = DATA_HEADER.unpack_from(datagram)
        return Data(seq, data_id, bytes(datagram[DATA_HEADER.size:]))
    layout = _BY_TYPE_ID.get(type_id)
    if layout is None:
        known = type_id in PduType._value2member_map_
        raise PduError(ErrorCode.NOT_SUPPORTED_PDU, "defined by DCP 1.0, not supported here" if known
                       else "unknown type id")
    if type_id in _NETWORK_INFORMATION:
        _check_transport(datagram)
    fixed = layout.struct.size
    if len(datagram) != fixed and not (layout.tail and len(datagram) > fixed):
        raise _length_error(datagram, fixed, at_least=bool(layout.tail))
    decoders, values = _DECODERS[type_id], layout.struct.unpack_from(datagram)
    kwargs = {name: decode_field(value) for (name, decode_field), value in zip(decoders, values[1:])}
    if layout.tail:
        kwargs[layout.tail] = bytes(datagram[fixed:])
    return layout.cls(**kwargs)


def _length_error(datagram, expected: int, at_least: bool) -> PduError:
    return PduError(ErrorCode.INVALID_LENGTH,
                    f"{len(datagram)} bytes, expected {'at least ' if at_least else ''}{expected}")


def _check_transport(datagram) -> None:
    """The network information's layout depends on its transport protocol (byte 6): only IPv4 ones are read."""
    if len(datagram) < 7:
        raise _length_error(datagram, 13, at_least=False)
    protocol = _CONVERT_ON_DECODE["transport_protocol"](datagram[6])
    if protocol not in _IPV4_TRANSPORTS:
        raise PduError(ErrorCode.NOT_SUPPORTED_TRANSPORT_PROTOCOL,
                       f"transport protocol {protocol.name} is not supported")
