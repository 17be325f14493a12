// A wheel contact slave built on DCPLib's slave API, for the interoperability tests: the penalty law of this
// project's penalty FMUs (fmus/common/penalty_model.h, a C port of contact_slaves/penalty.py)
// served the way DCPLib serves any slave, on its own threads, with its own state machine and sequence checks.
//
// usage: dcplib_contact_slave PORT DESCRIPTION_OUT NRT|SRT
// Writes its dcpSlaveDescription (DCPLib's writer) to DESCRIPTION_OUT, prints "ready" and serves 127.0.0.1:PORT
// until killed. Variables: value reference k + 1 is the law's r[k]: inputs 1-24 (Modelica frame_a names),
// parameters 25-32, outputs 33-42 (frame_a.f / frame_a.t: the cut force and torque resolved in frame_a).
#include <cstdio>
#include <cstdlib>
#include <iostream>  // before DCPLib's headers, which use std::cout and std::unique_ptr without including them
#include <memory>
#include <string>

#include <dcp/driver/ethernet/udp/UdpDriver.hpp>
#include <dcp/logic/DcpManagerSlave.hpp>
#include <dcp/xml/DcpSlaveDescriptionWriter.hpp>

#include "penalty_model.h"

namespace {

const int N_VALUES = 42, N_INPUTS = 24, FIRST_PARAMETER = 24, FIRST_OUTPUT = 32;
const char *NAMES[N_VALUES] = {
    "frame_a.r_0[1]", "frame_a.r_0[2]", "frame_a.r_0[3]",
    "frame_a.R.T[1,1]", "frame_a.R.T[1,2]", "frame_a.R.T[1,3]", "frame_a.R.T[2,1]", "frame_a.R.T[2,2]",
    "frame_a.R.T[2,3]", "frame_a.R.T[3,1]", "frame_a.R.T[3,2]", "frame_a.R.T[3,3]",
    "v_0[1]", "v_0[2]", "v_0[3]", "frame_a.R.w[1]", "frame_a.R.w[2]", "frame_a.R.w[3]",
    "terrain.point[1]", "terrain.point[2]", "terrain.point[3]",
    "terrain.normal[1]", "terrain.normal[2]", "terrain.normal[3]",
    "radius", "stiffness", "damping", "mu", "v_reg", "prediction_steps", "rim_mass", "eps",
    "frame_a.f[1]", "frame_a.f[2]", "frame_a.f[3]", "frame_a.t[1]", "frame_a.t[2]", "frame_a.t[3]",
    "sinkage", "wheel_load", "slip", "friction_force"};
const char *UNITS[N_VALUES] = {
    "m", "m", "m", "1", "1", "1", "1", "1", "1", "1", "1", "1", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s",
    "m", "m", "m", "1", "1", "1",
    "m", "N/m", "N.s/m", "1", "m/s", "1", "kg", "m/s",
    "N", "N", "N", "N.m", "N.m", "N.m", "m", "N", "1", "N"};
// the wheel at rest on a level plane through the origin, and the penalty tier's default parameters
const double START[N_VALUES] = {PENALTY_START_VALUES};

std::shared_ptr<CommonCausality_t> float64_with(int k) {
    std::shared_ptr<CommonCausality_t> causality = make_CommonCausality_ptr<float64_t>();
    causality->Float64->unit = std::make_shared<std::string>(UNITS[k]);
    causality->Float64->start = std::make_shared<std::vector<float64_t>>(1, START[k]);
    return causality;
}

SlaveDescription_t description(uint16_t port, DcpOpMode op_mode) {
    SlaveDescription_t d = make_SlaveDescription(1, 0, "dcplib_penalty_contact", "6f1c2a6e-3b52-4d3c-9a57-1b0de2c0a101");
    if (op_mode == DcpOpMode::NRT) {
        d.OpMode.NonRealTime = make_NonRealTime_ptr();
    } else {
        d.OpMode.SoftRealTime = make_SoftRealTime_ptr();
    }
    Resolution_t resolution = make_Resolution();  // 1/1000 s, fixed: the rover's communication step
    d.TimeRes.resolutions.push_back(resolution);
    d.TransportProtocols.UDP_IPv4 = make_UDP_ptr();
    d.TransportProtocols.UDP_IPv4->Control = make_Control_ptr("127.0.0.1", port);
    d.TransportProtocols.UDP_IPv4->DAT_input_output = make_DAT_ptr();
    d.TransportProtocols.UDP_IPv4->DAT_input_output->availablePortRanges.push_back(make_AvailablePortRange(1024, 65535));
    d.CapabilityFlags.canAcceptConfigPdus = true;
    d.CapabilityFlags.canHandleVariableSteps = false;
    for (int k = 0; k < N_VALUES; k++) {
        if (k < FIRST_PARAMETER) {
            d.Variables.push_back(make_Variable_input(NAMES[k], k + 1, float64_with(k)));
        } else if (k < FIRST_OUTPUT) {
            d.Variables.push_back(make_Variable_parameter(NAMES[k], k + 1, float64_with(k)));
        } else {
            std::shared_ptr<Output_t> output = make_Output_ptr<float64_t>();
            output->Float64->unit = std::make_shared<std::string>(UNITS[k]);
            d.Variables.push_back(make_Variable_output(NAMES[k], k + 1, output));
        }
    }
    return d;
}

class PenaltySlave {
public:
    PenaltySlave(uint16_t port, DcpOpMode op_mode)
        : driver("127.0.0.1", port), manager(description(port, op_mode), driver.getDcpDriver()) {
        auto step = std::bind(&PenaltySlave::step, this, std::placeholders::_1);
        manager.setConfigureCallback<SYNC>(std::bind(&PenaltySlave::configure, this));
        manager.setTimeResListener<SYNC>([this](uint32_t numerator, uint32_t denominator) {
            step_s = double(numerator) / double(denominator);
        });
        manager.setSynchronizingNRTStepCallback<SYNC>(step);
        manager.setSynchronizedNRTStepCallback<SYNC>(step);
        manager.setRunningNRTStepCallback<SYNC>(step);
        manager.setSynchronizingStepCallback<SYNC>(step);
        manager.setSynchronizedStepCallback<SYNC>(step);
        manager.setRunningStepCallback<SYNC>(step);
    }

    void serve() { manager.start(); }

private:
    void configure() {
        for (int k = 0; k < N_VALUES; k++) {
            value[k] = k < FIRST_PARAMETER ? manager.getInput<float64_t *>(k + 1)
                       : k < FIRST_OUTPUT ? manager.getParameter<float64_t *>(k + 1)
                                          : manager.getOutput<float64_t *>(k + 1);
        }
    }

    void step(uint64_t steps) {
        double r[N_VALUES];
        char message[256] = "";
        for (int k = 0; k < FIRST_OUTPUT; k++) r[k] = *value[k];
        if (model_step(r, steps * step_s, message) != 0) {
            std::cerr << "dcplib_contact_slave: " << message << std::endl;
        }
        for (int k = FIRST_OUTPUT; k < N_VALUES; k++) *value[k] = r[k];
    }

    UdpDriver driver;
    DcpManagerSlave manager;
    float64_t *value[N_VALUES] = {};
    double step_s = 1e-3;
};

}  // namespace

int main(int argc, char *argv[]) {
    if (argc != 4) {
        std::cerr << "usage: dcplib_contact_slave PORT DESCRIPTION_OUT NRT|SRT" << std::endl;
        return 2;
    }
    uint16_t port = uint16_t(std::atoi(argv[1]));
    DcpOpMode op_mode = std::string(argv[3]) == "SRT" ? DcpOpMode::SRT : DcpOpMode::NRT;
    if (!writeDcpSlaveDescription(description(port, op_mode), argv[2])) {
        std::cerr << "dcplib_contact_slave: cannot write " << argv[2] << std::endl;
        return 2;
    }
    PenaltySlave slave(port, op_mode);
    std::cout << "ready" << std::endl;
    slave.serve();
}
