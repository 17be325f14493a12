// Every PDU type this project reads or writes, built by DCPLib's own PDU classes and printed as the bytes DCPLib
// sends over UDP (serializePdu(), getPduSize() long): one line "<case> <hex>" each, for the conformance test
// tests/test_dcplib_interop.py::test_every_pdu_is_byte_for_byte_the_one_dcplib_builds to compare with.
#include <cstdio>
#include <iostream>  // before DCPLib's headers, which use std::cout and std::unique_ptr without including them
#include <memory>

#include <dcp/helper/Helper.hpp>
#include <dcp/model/pdu/DcpPduFactory.hpp>

namespace {

void print(const char *name, DcpPdu &&pdu) {
    std::printf("%s ", name);
    const unsigned char *bytes = pdu.serializePdu();
    for (size_t i = 0; i < pdu.getPduSize(); i++) std::printf("%02x", bytes[i]);
    std::printf("\n");
}

}  // namespace

int main() {
    const uint32_t ip = 0xc0a80114;  // 192.168.1.20 as asio's address_v4::to_ulong()
    const double value = 1.5;
    const double payload[2] = {1.0, -2.0};
    print("register", DcpPduStcRegister(0x0102, 1, DcpState::ALIVE, convertToUUID("12345678-9abc-def0-1122-334455667788"),
                                        DcpOpMode::SRT, 1, 0));
    print("deregister", DcpPduStc(DcpPduType::STC_deregister, 0x0203, 1, DcpState::STOPPED));
    print("prepare", DcpPduStc(DcpPduType::STC_prepare, 3, 1, DcpState::CONFIGURATION));
    print("configure", DcpPduStc(DcpPduType::STC_configure, 4, 1, DcpState::PREPARED));
    print("initialize", DcpPduStc(DcpPduType::STC_initialize, 5, 1, DcpState::CONFIGURED));
    print("run", DcpPduStcRun(6, 1, DcpState::CONFIGURED, 1700000000));
    print("do_step", DcpPduStcDoStep(7, 1, DcpState::RUNNING, 3));
    print("send_outputs", DcpPduStc(DcpPduType::STC_send_outputs, 8, 1, DcpState::COMPUTED));
    print("stop", DcpPduStc(DcpPduType::STC_stop, 9, 1, DcpState::RUNNING));
    print("reset", DcpPduStc(DcpPduType::STC_reset, 10, 1, DcpState::STOPPED));
    print("time_res", DcpPduCfgTimeRes(11, 1, 1, 1000));
    print("steps", DcpPduCfgSteps(12, 1, 4, 2));
    print("input", DcpPduCfgInput(13, 1, 1, 3, 0x0102030405060708ULL, DcpDataType::float64));
    print("output", DcpPduCfgOutput(14, 1, 2, 5, 20));
    print("clear", DcpPduBasic(DcpPduType::CFG_clear, 15, 1));
    print("target_network", DcpPduCfgNetworkInformationIPv4(DcpPduType::CFG_target_network_information, 16, 1, 2,
                                                            5555, ip, DcpTransportProtocol::UDP_IPv4));
    print("source_network", DcpPduCfgNetworkInformationIPv4(DcpPduType::CFG_source_network_information, 17, 1, 1,
                                                            50000, ip, DcpTransportProtocol::UDP_IPv4));
    print("parameter", DcpPduCfgParameter(18, 1, 30, DcpDataType::float64,
                                          reinterpret_cast<const uint8_t *>(&value), sizeof value));
    print("scope", DcpPduCfgScope(19, 1, 1, DcpScope::Run_NonRealTime));
    print("inf_state", DcpPduBasic(DcpPduType::INF_state, 20, 1));
    print("inf_error", DcpPduBasic(DcpPduType::INF_error, 21, 1));
    print("ack", DcpPduRspAck(1, 0x0104));
    print("nack", DcpPduRspNack(DcpPduType::RSP_nack, 1, 5, 6, DcpError::PROTOCOL_ERROR_PDU_NOT_ALLOWED_IN_THIS_STATE));
    print("state_ack", DcpPduRspStateAck(1, 20, DcpState::RUNNING));
    print("error_ack", DcpPduRspErrorAck(DcpPduType::RSP_error_ack, 1, 21, DcpError::INVALID_LENGTH));
    print("state_changed", DcpPduNtfStateChanged(1, DcpState::COMPUTED));
    print("data", DcpPduDatInputOutput(0x1234, 1, reinterpret_cast<const uint8_t *>(payload), sizeof payload));
    return 0;
}
