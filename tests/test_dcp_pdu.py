"""DCP 1.0 PDU codec: byte-level conformance against datagrams derived by hand from DCPLib's PDU classes
(`include/core/dcp/model/pdu/*.hpp` in ../shared/third_party/DCPLib: each GET_FUN(name, type, offset) is a field at
that byte offset after the type id, SIZE_HANDLING(n) the PDU's length; what DCPLib puts on the wire), round trips, strict rejection of malformed datagrams, a fuzz, sequence ids,
and the lossy relay the protocol tests use."""
from __future__ import annotations

import math
import random
import socket
import threading
import uuid

import numpy as np
import pytest

from cosim.dcp.pdu import (DATA_HEADER, MAX_DATAGRAM_BYTES, Ack, ConfigClear, ConfigInput, ConfigOutput,
                           ConfigParameter, ConfigScope, Configure, Data, DataType, Deregister, DoStep, ErrorAck,
                           ErrorCode, InfError, InfState, Initialize, Nack, OpMode, PduError, PduType, Prepare,
                           Register, Reset, Run, Scope, SendOutputs, SourceNetworkInformation, State, StateAck,
                           StateChanged, Steps, Stop, TargetNetworkInformation, TimeRes, TransportProtocol, data_header,
                           decode, encode, seq_after)
from dcp_relay import Faults, LossyRelay

UUID_TEXT = "12345678-9abc-def0-1122-334455667788"
UDP = TransportProtocol.UDP_IPV4

# (PDU, its datagram derived by hand from DCPLib's class of that PDU, cited above each group: fields at the GET_FUN
# offsets, little-endian as DCPLib writes them on x86, the length its SIZE_HANDLING)
CONFORMANCE = [
    # DcpPduBasic.hpp: getPduSeqId u16 @1, getReceiver u8 @3; DcpPduStc.hpp: getStateId u8 @4 (5 bytes);
    # DcpPduStcRegister.hpp: getSlaveUuid 16 bytes @5 (dcp/helper/Helper.hpp convertToUUID: the bytes in the order
    # the text writes them), getOpMode @21, getMajorVersion @22, getMinorVersion @23, SIZE_HANDLING(24)
    (Register(1, 1, State.ALIVE, uuid.UUID(UUID_TEXT).bytes, OpMode.NRT, 1, 0),
     "01"                                    # type STC_register
     "0100"                                  # pdu_seq_id 1
     "01"                                    # receiver 1
     "00"                                    # state_id ALIVE
     "12345678 9abc def0 1122 334455667788"  # slave_uuid, bytes in the order the UUID's text writes them
     "02"                                    # op_mode NRT
     "01 00"),                               # major_version 1, minor_version 0
    (Register(2, 7, State.ALIVE, bytes(range(16)), OpMode.SRT, 1, 0),
     "01 0200 07 00 000102030405060708090a0b0c0d0e0f 01 01 00"),  # op_mode SRT = 1
    (Deregister(0x0203, 1, State.STOPPED),
     "02 0302 01 10"),                       # STC_deregister, seq 0x0203, receiver 1, STOPPED = 16
    (Prepare(3, 1, State.CONFIGURATION),
     "03 0300 01 01"),
    (Configure(4, 1, State.PREPARED),
     "04 0400 01 03"),
    (Initialize(5, 1, State.CONFIGURED),
     "05 0500 01 05"),
    # DcpPduStcRun.hpp: getStartTime i64 @5, SIZE_HANDLING(13)
    (Run(6, 1, State.CONFIGURED, 1_700_000_000),
     "06 0600 01 05"
     "00f1536500000000"),                    # start_time i64 = 0x6553f100
    (Run(6, 1, State.CONFIGURED, -1),
     "06 0600 01 05 ffffffffffffffff"),      # start_time -1 (two's complement)
    # DcpPduStcDoStep.hpp: getSteps u32 @5, SIZE_HANDLING(9)
    (DoStep(5, 1, State.RUNNING, 1),
     "07 0500 01 0b 01000000"),              # STC_do_step, seq 5, receiver 1, RUNNING = 11, steps u32 1
    (SendOutputs(8, 1, State.COMPUTED),
     "08 0800 01 0d"),                       # COMPUTED = 13
    (Stop(9, 1, State.RUNNING),
     "09 0900 01 0b"),
    (Reset(10, 1, State.STOPPED),
     "0a 0a00 01 10"),
    # DcpPduCfgTimeRes.hpp: getNumerator u32 @4, getDenominator u32 @8, SIZE_HANDLING(12)
    (TimeRes(11, 1, 1, 1000),
     "20 0b00 01"                            # CFG_time_res, seq 11, receiver 1
     "01000000"                              # numerator u32 1
     "e8030000"),                            # denominator u32 1000
    # DcpPduCfgSteps.hpp: getSteps u32 @4, getDataId u16 @8, SIZE_HANDLING(10)
    (Steps(12, 1, 2, 1),
     "21 0c00 01"
     "01000000"                              # steps u32 1 (before data_id on the wire)
     "0200"),                                # data_id u16 2
    # DcpPduCfgInput.hpp: getDataId u16 @4, getPos u16 @6, getTargetVr u64 @8, getSourceDataType u8 @16 (17)
    (ConfigInput(13, 1, 1, 3, 0x0102030405060708, DataType.FLOAT64),
     "22 0d00 01"
     "0100"                                  # data_id 1
     "0300"                                  # pos 3
     "0807060504030201"                      # target_vr u64
     "09"),                                  # source_data_type float64 = 9
    # DcpPduCfgOutput.hpp: getDataId @4, getPos @6, getSourceVr u64 @8, SIZE_HANDLING(16)
    (ConfigOutput(14, 1, 2, 0, 20),
     "23 0e00 01 0200 0000 1400000000000000"),  # data_id 2, pos 0, source_vr 20
    # DcpPduBasic.hpp: CFG_clear, INF_state and INF_error are the basic 4 bytes
    (ConfigClear(15, 1),
     "24 0f00 01"),
    # DcpPduCfgNetworkInformation.hpp: getDataId u16 @4, getTransportProtocol u8 @6; its IPv4 form getPort u16
    # @7, getIpAddress u32 @9, SIZE_HANDLING(13) (asio's address_v4::to_ulong(); the dissector prints bytes 12..9)
    (TargetNetworkInformation(16, 1, 2, UDP, 5555, "127.0.0.1"),
     "25 1000 01"
     "0200"                                  # data_id 2
     "00"                                    # transport_protocol UDP_IPv4 = 0
     "b315"                                  # port 5555 = 0x15b3
     "0100007f"),                            # ip_address 0x7f000001 = 127.0.0.1
    (SourceNetworkInformation(17, 1, 1, UDP, 50000, "192.168.1.20"),
     "26 1100 01 0100 00 50c3 1401a8c0"),    # port 0xc350, ip 0xc0a80114
    (SourceNetworkInformation(17, 1, 1, TransportProtocol.TCP_IPV4, 80, "10.0.0.2"),
     "26 1100 01 0100 04 5000 0200000a"),    # TCP_IPv4 = 4 has the same layout
    # DcpPduCfgParameter.hpp: getParameterVr u64 @4, getSourceDataType u8 @12, getConfiguration @13
    (ConfigParameter(18, 1, 30, DataType.FLOAT64, bytes.fromhex("000000000000f83f")),
     "27 1200 01"
     "1e00000000000000"                      # parameter_vr u64 30
     "09"                                    # source_data_type float64
     "000000000000f83f"),                    # configuration: 1.5 as float64
    (ConfigParameter(18, 1, 30, DataType.UINT8, b""),
     "27 1200 01 1e00000000000000 00"),      # an empty configuration
    # DcpPduCfgScope.hpp: getDataId u16 @4, getScope u8 @6, SIZE_HANDLING(7)
    (ConfigScope(19, 1, 1, Scope.RUN_NON_REAL_TIME),
     "2b 1300 01 0100 02"),                  # data_id 1, scope Run_NonRealTime = 2
    (InfState(20, 1),
     "80 1400 01"),
    (InfError(21, 1),
     "81 1500 01"),
    # the responses as DCPLib lays them out: include/core/dcp/model/pdu/DcpPduRspAck.hpp (GET_FUN offsets count
    # from the type id: getRespSeqId u16 @1, getSender u8 @3, SIZE_HANDLING(4)); the other responses derive from it
    (Ack(4, 1),
     "b0"                                    # RSP_ack
     "0400"                                  # resp_seq_id 4 @1
     "01"),                                  # sender 1 @3
    (Ack(0x0102, 7),
     "b0 0201 07"),                          # resp_seq_id 0x0102 little-endian, then the sender
    # DcpPduRspNack.hpp: getExpSeqId u16 @4, getErrorCode u16 @6, SIZE_HANDLING(8)
    (Nack(5, 1, ErrorCode.PDU_NOT_ALLOWED_IN_THIS_STATE, 6),
     "b1 0500 01"
     "0600"                                  # exp_seq_id 6 @4
     "0310"),                                # error_code 0x1003 @6
    # DcpPduRspStateAck.hpp: getStateId u8 @4, SIZE_HANDLING(5)
    (StateAck(20, 1, State.RUNNING),
     "b2 1400 01 0b"),
    # DcpPduRspErrorAck.hpp: getErrorCode u16 @4, SIZE_HANDLING(6)
    (ErrorAck(21, 1, ErrorCode.NONE),
     "b3 1500 01 0000"),
    (ErrorAck(21, 1, ErrorCode.INVALID_LENGTH),
     "b3 1500 01 0120"),                     # 0x2001
    # DcpPduNtfStateChanged.hpp: getSender u8 @1, getStateId u8 @2, SIZE_HANDLING(3)
    (StateChanged(1, State.COMPUTED),
     "e0 01 0d"),                            # NTF_state_changed, sender 1, COMPUTED
    # DcpPduDatInputOutput.hpp: getPduSeqId u16 @1, getDataId u16 @3, getPayload @5
    (Data(0x1234, 1, bytes.fromhex("000000000000f03f 00000000000000c0")),
     "f0"                                    # DAT_input_output
     "3412"                                  # pdu_seq_id 0x1234
     "0100"                                  # data_id 1
     "000000000000f03f"                      # 1.0
     "00000000000000c0"),                    # -2.0
    (Data(0, 2, b""),
     "f0 0000 0200"),                        # no payload
]
CASES = [(pdu, bytes.fromhex(text)) for pdu, text in CONFORMANCE]
IDS = [f"{type(pdu).__name__}-{i}" for i, (pdu, _) in enumerate(CASES)]
VARIABLE_LENGTH = (Data, ConfigParameter)
PDU_CLASSES = {Register, Deregister, Prepare, Configure, Initialize, Run, DoStep, SendOutputs, Stop, Reset, TimeRes,
               Steps, ConfigInput, ConfigOutput, ConfigClear, TargetNetworkInformation, SourceNetworkInformation,
               ConfigParameter, ConfigScope, InfState, InfError, Ack, Nack, StateAck, ErrorAck, StateChanged, Data}


def pdu_error(datagram) -> PduError:
    with pytest.raises(PduError) as info:
        decode(datagram)
    return info.value


# --- (a) conformance ---------------------------------------------------------------------------------------------

def test_every_pdu_type_of_the_design_has_a_hand_written_datagram():
    assert {type(pdu) for pdu, _ in CASES} == PDU_CLASSES


@pytest.mark.parametrize("pdu, datagram", CASES, ids=IDS)
def test_encode_writes_the_hand_written_bytes(pdu, datagram):
    assert encode(pdu) == datagram


@pytest.mark.parametrize("pdu, datagram", CASES, ids=IDS)
def test_decode_reads_the_hand_written_bytes(pdu, datagram):
    decoded = decode(datagram)
    assert decoded == pdu and type(decoded) is type(pdu)
    assert decode(bytearray(datagram)) == pdu == decode(memoryview(datagram))


def test_type_ids_and_enum_values_are_those_of_dcp_1_0():
    assert {t.name: t.value for t in PduType} == {
        "STC_REGISTER": 1, "STC_DEREGISTER": 2, "STC_PREPARE": 3, "STC_CONFIGURE": 4, "STC_INITIALIZE": 5,
        "STC_RUN": 6, "STC_DO_STEP": 7, "STC_SEND_OUTPUTS": 8, "STC_STOP": 9, "STC_RESET": 10,
        "CFG_TIME_RES": 0x20, "CFG_STEPS": 0x21, "CFG_INPUT": 0x22, "CFG_OUTPUT": 0x23, "CFG_CLEAR": 0x24,
        "CFG_TARGET_NETWORK_INFORMATION": 0x25, "CFG_SOURCE_NETWORK_INFORMATION": 0x26, "CFG_PARAMETER": 0x27,
        "CFG_TUNABLE_PARAMETER": 0x28, "CFG_PARAM_NETWORK_INFORMATION": 0x29, "CFG_LOGGING": 0x2A,
        "CFG_SCOPE": 0x2B, "INF_STATE": 0x80, "INF_ERROR": 0x81, "INF_LOG": 0x82, "RSP_ACK": 0xB0,
        "RSP_NACK": 0xB1, "RSP_STATE_ACK": 0xB2, "RSP_ERROR_ACK": 0xB3, "RSP_LOG_ACK": 0xB4,
        "NTF_STATE_CHANGED": 0xE0, "NTF_LOG": 0xE1, "DAT_INPUT_OUTPUT": 0xF0, "DAT_PARAMETER": 0xF1}
    assert [s.name for s in State] == [
        "ALIVE", "CONFIGURATION", "PREPARING", "PREPARED", "CONFIGURING", "CONFIGURED", "INITIALIZING",
        "INITIALIZED", "SENDING_I", "SYNCHRONIZING", "SYNCHRONIZED", "RUNNING", "COMPUTING", "COMPUTED",
        "SENDING_D", "STOPPING", "STOPPED", "ERROR_HANDLING", "ERROR_RESOLVED"]
    assert [s.value for s in State] == list(range(19))
    assert (OpMode.HRT, OpMode.SRT, OpMode.NRT) == (0, 1, 2)
    assert [d.value for d in DataType] == list(range(12)) and DataType.FLOAT64 == 9
    assert (TransportProtocol.UDP_IPV4, TransportProtocol.TCP_IPV4) == (0, 4)
    assert (ErrorCode.PROTOCOL_ERROR_GENERIC, ErrorCode.PDU_NOT_ALLOWED_IN_THIS_STATE, ErrorCode.INVALID_LENGTH,
            ErrorCode.INVALID_OP_MODE, ErrorCode.INVALID_STATE_ID, ErrorCode.INVALID_UUID,
            ErrorCode.INVALID_SEQUENCE_ID, ErrorCode.INCOMPLETE_CONFIGURATION,
            ErrorCode.NOT_SUPPORTED_TRANSPORT_PROTOCOL, ErrorCode.NOT_SUPPORTED_PDU,
            ErrorCode.NOT_SUPPORTED_PDU_SIZE) == (
        0x1001, 0x1003, 0x2001, 0x2008, 0x200D, 0x2011, 0x2013, 0x300A, 0x4004, 0x4005, 0x4006)


def test_data_fast_path_reads_the_same_header_as_decode():
    datagram = bytes.fromhex("f0 3412 0100 000000000000f03f")
    assert data_header(datagram) == (0x1234, 1)
    assert DATA_HEADER.size == 5 and DATA_HEADER.unpack_from(datagram) == (0xF0, 0x1234, 1)
    for not_data in (b"", b"\xf0\x01\x00\x01", bytes.fromhex("07 0500 01 0b 01000000"),
                     bytes.fromhex("f1 0100 0100"), b"\xf0" + bytes(MAX_DATAGRAM_BYTES)):
        assert data_header(not_data) is None


# --- (b) round trips ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("pdu", [
    Data(65535, 65535, b"\xff"), Data(0, 0, b""), DoStep(65535, 255, State.ERROR_RESOLVED, 2**32 - 1),
    Run(1, 1, State.SYNCHRONIZED, -2**63), Run(1, 1, State.SYNCHRONIZED, 2**63 - 1),
    TimeRes(65535, 255, 2**32 - 1, 2**32 - 1), Steps(0, 0, 65535, 2**32 - 1),
    ConfigInput(1, 1, 65535, 65535, 2**64 - 1, DataType.BINARY), ConfigOutput(1, 1, 65535, 65535, 2**64 - 1),
    TargetNetworkInformation(1, 1, 65535, UDP, 65535, "255.255.255.255"),
    SourceNetworkInformation(1, 1, 0, UDP, 0, "0.0.0.0"), Register(65535, 255, State.ALIVE, b"\xff" * 16,
                                                                   OpMode.HRT, 255, 255),
    Nack(65535, 255, ErrorCode.NOT_SUPPORTED_PDU_SIZE, 65535), Nack(1, 1, 0x7777, 2),  # a code newer than 1.0
    ConfigParameter(1, 1, 2**64 - 1, DataType.STRING, "ü".encode() * 100),
    Data(7, 1, bytes(MAX_DATAGRAM_BYTES - 5)),
])
def test_round_trip_at_the_field_limits(pdu):
    assert decode(encode(pdu)) == pdu


def test_data_sequence_ids_wrap_at_65535():
    datagrams = [encode(Data(seq % 2**16, 1, b"")) for seq in range(65534, 65538)]
    assert [data_header(d)[0] for d in datagrams] == [65534, 65535, 0, 1]
    assert [seq_after(data_header(a)[0], data_header(b)[0]) for a, b in zip(datagrams, datagrams[1:])] == [1, 1, 1]


def test_float64_payload_round_trips_bit_exactly():
    values = np.array([-0.0, 0.0, 5e-324, -2.2250738585072014e-308 / 3, np.inf, -np.inf, np.nan, 1e308, -1.0],
                      dtype="<f8")
    pdu = decode(encode(Data(3, 2, values.tobytes())))
    back = np.frombuffer(pdu.payload, dtype="<f8")
    assert back.tobytes() == values.tobytes()
    assert math.copysign(1.0, back[0]) == -1.0 and back[2] == 5e-324 and math.isnan(back[6])


@pytest.mark.parametrize("pdu", [
    Data(65536, 1, b""), DoStep(1, 1, State.RUNNING, -1), Register(1, 1, State.ALIVE, bytes(15), OpMode.NRT),
    TargetNetworkInformation(1, 1, 2, UDP, 70000, "127.0.0.1"),
    TargetNetworkInformation(1, 1, 2, UDP, 1, "localhost"), Ack(1.5, 1), Data(1, 1, bytes(MAX_DATAGRAM_BYTES)),
])
def test_encode_refuses_values_that_do_not_fit_the_wire(pdu):
    with pytest.raises(ValueError):
        encode(pdu)


# --- (c) strict decode -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("pdu, datagram", CASES, ids=IDS)
def test_every_truncation_is_an_invalid_length(pdu, datagram):
    shortest_valid = len(encode(_without_tail(pdu))) if isinstance(pdu, VARIABLE_LENGTH) else len(datagram)
    for size in range(shortest_valid):
        error = pdu_error(datagram[:size])
        assert error.code == ErrorCode.INVALID_LENGTH, size
        assert error.type_id == (datagram[0] if size else None)


def _without_tail(pdu):
    if isinstance(pdu, Data):
        return Data(pdu.seq, pdu.data_id, b"")
    return ConfigParameter(pdu.seq, pdu.receiver, pdu.parameter_vr, pdu.source_data_type, b"")


@pytest.mark.parametrize("pdu, datagram", [case for case in CASES if not isinstance(case[0], VARIABLE_LENGTH)],
                         ids=[i for i, case in zip(IDS, CASES) if not isinstance(case[0], VARIABLE_LENGTH)])
def test_one_byte_more_is_an_invalid_length(pdu, datagram):
    error = pdu_error(datagram + b"\x00")
    assert error.code == ErrorCode.INVALID_LENGTH and error.type_id == datagram[0]


def test_a_malformed_request_carries_its_seq_for_the_nack():
    error = pdu_error(bytes.fromhex("07 2a00 01 0b 0100"))  # STC_do_step, seq 42, steps cut short
    assert (error.code, error.type_id, error.seq) == (ErrorCode.INVALID_LENGTH, 0x07, 42)
    assert "STC_DO_STEP" in str(error) and "\n" not in str(error)
    assert pdu_error(b"\x07\x2a").seq is None  # too short to hold a seq
    assert pdu_error(bytes.fromhex("b0 01 0400 00")).seq is None  # a response: its seq answers someone else's


def test_unknown_type_ids_are_not_supported():
    known = {t.value for t in PduType}
    for type_id in set(range(256)) - known:
        error = pdu_error(bytes([type_id]) + bytes(8))
        assert (error.code, error.type_id) == (ErrorCode.NOT_SUPPORTED_PDU, type_id)


@pytest.mark.parametrize("type_id", [PduType.CFG_TUNABLE_PARAMETER, PduType.CFG_PARAM_NETWORK_INFORMATION,
                                     PduType.CFG_LOGGING, PduType.INF_LOG, PduType.RSP_LOG_ACK, PduType.NTF_LOG,
                                     PduType.DAT_PARAMETER])
def test_dcp_types_not_used_here_are_not_supported_and_can_be_nacked(type_id):
    error = pdu_error(bytes([type_id]) + bytes.fromhex("0900 01 000000000000"))
    assert (error.code, error.type_id) == (ErrorCode.NOT_SUPPORTED_PDU, type_id)
    if type_id < 0xB0 or type_id >= 0xF0:
        assert error.seq == 9


@pytest.mark.parametrize("datagram, code", [
    ("05 0100 01 13", ErrorCode.INVALID_STATE_ID),              # state 19: one past ERROR_RESOLVED
    ("07 0100 01 ff 01000000", ErrorCode.INVALID_STATE_ID),
    ("01 0100 01 00 000102030405060708090a0b0c0d0e0f 03 01 00", ErrorCode.INVALID_OP_MODE),
    ("22 0100 01 0100 0000 0100000000000000 0c", ErrorCode.INVALID_SOURCE_DATA_TYPE),  # 12 is DCPLib-internal
    ("27 0100 01 0100000000000000 ff 00", ErrorCode.INVALID_SOURCE_DATA_TYPE),
    ("25 0100 01 0200 05 b315 0100007f", ErrorCode.INVALID_TRANSPORT_PROTOCOL),
    ("26 0100 01 0100 ff b315 0100007f", ErrorCode.INVALID_TRANSPORT_PROTOCOL),
    ("25 0100 01 0200 02 0000", ErrorCode.NOT_SUPPORTED_TRANSPORT_PROTOCOL),  # CAN_BASED: another layout
    ("2b 0100 01 0100 03", ErrorCode.INVALID_SCOPE),
    ("b2 01 0100 14", ErrorCode.INVALID_STATE_ID),
    ("e0 01 80", ErrorCode.INVALID_STATE_ID),
])
def test_bad_enum_values_are_refused_with_their_error_code(datagram, code):
    datagram = bytes.fromhex(datagram)
    error = pdu_error(datagram)
    assert (error.code, error.type_id) == (code, datagram[0])


def test_oversized_datagrams_are_not_supported():
    assert decode(b"\xf0\x01\x00\x01\x00" + bytes(MAX_DATAGRAM_BYTES - 5)).seq == 1
    error = pdu_error(b"\xf0\x01\x00\x01\x00" + bytes(MAX_DATAGRAM_BYTES - 4))
    assert error.code == ErrorCode.NOT_SUPPORTED_PDU_SIZE


# --- (d) fuzz ----------------------------------------------------------------------------------------------------

def _fuzz_datagrams(count: int, seed: int):
    rng = np.random.default_rng(seed)
    valid = [datagram for _, datagram in CASES]
    type_ids = np.array([t.value for t in PduType], dtype=np.uint8)
    for i in range(count):
        kind = i % 4
        if kind == 0:  # random bytes of a random length
            yield rng.integers(0, 256, rng.integers(0, 40), dtype=np.uint8).tobytes()
        elif kind == 1:  # random bytes behind a real type id
            body = rng.integers(0, 256, rng.integers(0, 30), dtype=np.uint8).tobytes()
            yield bytes([rng.choice(type_ids)]) + body
        elif kind == 2:  # a valid PDU with a few bytes changed
            datagram = bytearray(valid[rng.integers(len(valid))])
            for position in rng.integers(0, len(datagram), rng.integers(1, 4)):
                datagram[position] = rng.integers(0, 256)
            yield bytes(datagram)
        else:  # a valid PDU cut or extended at random
            datagram = valid[rng.integers(len(valid))]
            cut = rng.integers(0, len(datagram) + 1)
            yield datagram[:cut] + rng.integers(0, 256, rng.integers(0, 3), dtype=np.uint8).tobytes()


def test_fuzz_decode_returns_a_pdu_that_re_encodes_exactly_or_raises_pdu_error():
    decoded = refused = 0
    for datagram in _fuzz_datagrams(5000, seed=12):
        try:
            pdu = decode(datagram)
        except PduError as error:
            assert isinstance(error.code, ErrorCode)
            refused += 1
            continue
        assert encode(pdu) == datagram
        assert (data_header(datagram) is not None) == isinstance(pdu, Data)
        decoded += 1
    assert decoded > 500 and refused > 2000  # both branches exercised


# --- (e) sequence ids --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("last, new, after", [
    (0, 1, 1), (41, 42, 1), (65535, 0, 1), (65534, 1, 3), (10, 13, 3), (5, 5, 0), (5, 4, -1), (0, 65535, -1),
    (1, 65534, -3), (0, 32767, 32767), (0, 32768, -32768), (40000, 7232, -32768),
])
def test_seq_after(last, new, after):
    assert seq_after(last, new) == after


def test_seq_after_covers_every_distance_modulo_2_16():
    rng = random.Random(3)
    for _ in range(1000):
        last, distance = rng.randrange(2**16), rng.randrange(-32768, 32768)
        assert seq_after(last, (last + distance) % 2**16) == distance


# --- the lossy relay ---------------------------------------------------------------------------------------------

SENTINEL = b"end"  # not a PDU type any rule matches: it closes an exchange


class EchoServer:
    """Receives datagrams on 127.0.0.1, records them (all but the sentinel) and sends each back to its sender."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.address = self.sock.getsockname()
        self.received: list[bytes] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            try:
                datagram, sender = self.sock.recvfrom(65536)
            except OSError:
                return
            if datagram == b"stop":
                return
            if datagram != SENTINEL:
                self.received.append(datagram)
            self.sock.sendto(datagram, sender)

    def close(self):
        self.sock.sendto(b"stop", self.address)
        self.thread.join(5.0)
        self.sock.close()


@pytest.fixture
def echo():
    server = EchoServer()
    yield server
    server.close()


def exchange(relay: LossyRelay, datagrams: list[bytes], batch: int = 10) -> list[bytes]:
    """Sends the datagrams to the relay in batches, each closed by the sentinel (so that no socket buffer can
    overflow); the echoes that came back, sentinels left out."""
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    client.settimeout(5.0)
    echoes = []
    try:
        for start in range(0, len(datagrams), batch):
            for datagram in [*datagrams[start:start + batch], SENTINEL]:
                client.sendto(datagram, relay.address)
            while (echoed := client.recv(65536)) != SENTINEL:
                echoes.append(echoed)
        return echoes
    finally:
        client.close()


def seqs(datagrams):
    return [data_header(d)[0] for d in datagrams]


def test_relay_drops_duplicates_and_reorders_at_chosen_indices(echo):
    datagrams = [encode(Data(seq, 1, b"x")) for seq in range(10)]
    faults = Faults(types={PduType.DAT_INPUT_OUTPUT}, drop_at={3}, duplicate_at={5}, reorder_at={7})
    with LossyRelay(echo.address, to_server=faults) as relay:
        echoes = exchange(relay, datagrams)
    assert seqs(echo.received) == [0, 1, 2, 4, 5, 5, 6, 8, 7, 9]
    assert seqs(echoes) == seqs(echo.received)  # nothing done on the way back
    assert relay.dropped == {"to_server": 1, "to_client": 0}
    assert relay.duplicated == {"to_server": 1, "to_client": 0}
    assert relay.reordered == {"to_server": 1, "to_client": 0}


def test_relay_faults_only_the_chosen_types_with_seeded_probabilities(echo):
    control = [encode(DoStep(seq, 1, State.RUNNING, 1)) for seq in range(1, 101)]
    data = [encode(Data(seq, 2, b"")) for seq in range(100)]
    faults = Faults(types={PduType.DAT_INPUT_OUTPUT}, drop=0.2, duplicate=0.1)
    with LossyRelay(echo.address, to_client=faults, seed=5) as relay:
        echoes = exchange(relay, [d for pair in zip(control, data) for d in pair])
    assert len(echo.received) == 200  # the way to the server is clean
    back_data = [d for d in echoes if d[0] == PduType.DAT_INPUT_OUTPUT]
    assert [d for d in echoes if d[0] != PduType.DAT_INPUT_OUTPUT] == control  # control PDUs untouched
    assert relay.dropped["to_client"] > 5 and relay.duplicated["to_client"] > 2
    assert len(back_data) == 100 - relay.dropped["to_client"] + relay.duplicated["to_client"]
    assert relay.dropped["to_server"] == relay.duplicated["to_server"] == 0


def test_relay_rewrites_the_target_network_information_to_itself(echo):
    info = TargetNetworkInformation(7, 1, 2, UDP, 40000, "127.0.0.1")
    with LossyRelay(echo.address) as relay:
        echoes = exchange(relay, [encode(info)])
        rewritten = decode(echo.received[0])
        assert rewritten.port != 40000 and rewritten.port != relay.address[1]
        assert (rewritten.seq, rewritten.data_id, rewritten.ip) == (7, 2, "127.0.0.1")
    assert echoes == echo.received
