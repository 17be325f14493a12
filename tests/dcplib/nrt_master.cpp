// An NRT master built on DCPLib's master API, for the interoperability tests: it drives one slave through
// register -> configure -> run -> N steps -> stop -> deregister, one request at a time, each waited for (its
// RSP_ack and the states the slave announces), and records the slave's outputs of every step.
//
// usage: dcplib_nrt_master PLAN
// PLAN (whitespace-separated text):
//   master_port slave_port uuid numerator denominator steps_per_do_step
//   n_inputs vr ...        (data id 1, in payload order, Float64)
//   n_outputs vr ...       (data id 2)
//   inputs_path outputs_path
// inputs_path holds n_steps x n_inputs float64 (native byte order); outputs_path gets n_steps x n_outputs.
// Exit 0 after the slave is ALIVE again; 1 with one line on stderr on a NACK or a missing answer.
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <iostream>  // before DCPLib's headers, which use std::cout and std::unique_ptr without including them
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <dcp/driver/ethernet/udp/UdpDriver.hpp>
#include <dcp/helper/Helper.hpp>
#include <dcp/logic/DcpManagerMaster.hpp>

namespace {

const uint8_t SLAVE = 1;
const uint32_t LOOPBACK = 0x7f000001;  // 127.0.0.1 as asio's address_v4::to_ulong()

struct Plan {
    uint16_t master_port = 0, slave_port = 0;
    std::string uuid, inputs_path, outputs_path;
    uint32_t numerator = 1, denominator = 1000, steps = 1;
    std::vector<uint64_t> inputs, outputs;
};

Plan read_plan(const char *path) {
    std::ifstream in(path);
    Plan plan;
    size_t n;
    in >> plan.master_port >> plan.slave_port >> plan.uuid >> plan.numerator >> plan.denominator >> plan.steps;
    in >> n;
    plan.inputs.resize(n);
    for (auto &vr : plan.inputs) in >> vr;
    in >> n;
    plan.outputs.resize(n);
    for (auto &vr : plan.outputs) in >> vr;
    in >> plan.inputs_path >> plan.outputs_path;
    if (!in) throw std::runtime_error(std::string("cannot read the plan ") + path);
    return plan;
}

// What the slave has said so far, written by DCPLib's receiving thread, waited for by the master's.
class Replies {
public:
    void ack() { update([this] { acks++; }); }
    void nack(DcpError code) { update([this, code] { refusal = code; }); }
    void state_changed(DcpState s) { update([this, s] { state = s; }); }
    void data(size_t length, const uint8_t *payload) {
        update([this, length, payload] { last_data.assign(payload, payload + length); data_count++; });
    }

    // wait until `done` holds (under the lock); false on a NACK or after 5 s
    bool wait(const std::function<bool()> &done) {
        std::unique_lock<std::mutex> lock(mutex);
        return changed.wait_for(lock, std::chrono::seconds(5), [&] { return refusal != DcpError::NONE || done(); })
               && refusal == DcpError::NONE;
    }

    size_t acks = 0, data_count = 0;
    DcpState state = DcpState::ALIVE;
    DcpError refusal = DcpError::NONE;
    std::vector<uint8_t> last_data;

private:
    void update(const std::function<void()> &change) {
        {
            std::lock_guard<std::mutex> lock(mutex);
            change();
        }
        changed.notify_all();
    }

    std::mutex mutex;
    std::condition_variable changed;
};

class Master {
public:
    explicit Master(const Plan &plan) : plan(plan), driver("127.0.0.1", plan.master_port), manager(driver.getDcpDriver()) {
        uint8_t info[6];
        std::memcpy(info, &plan.slave_port, 2);
        std::memcpy(info + 2, &LOOPBACK, 4);
        driver.getDcpDriver().setSlaveNetworkInformation(SLAVE, info);
        driver.getDcpDriver().setTargetNetworkInformation(1, info);  // where this master's Data(1) goes
        manager.setAckReceivedListener<SYNC>([this](uint8_t, uint16_t) { replies.ack(); });
        manager.setNAckReceivedListener<SYNC>([this](uint8_t, uint16_t, DcpError code) { replies.nack(code); });
        manager.setStateChangedNotificationReceivedListener<SYNC>(
            [this](uint8_t, DcpState state) { replies.state_changed(state); });
        manager.setDataReceivedListener<SYNC>(
            [this](uint16_t, size_t length, uint8_t *payload) { replies.data(length, payload); });
        receiving = std::thread(&DcpManagerMaster::start, &manager);
        std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the socket bound before the first request
    }

    ~Master() {
        manager.stop();
        receiving.join();
    }

    void run(const std::vector<double> &inputs, std::vector<double> &outputs) {
        size_t n_in = plan.inputs.size(), n_out = plan.outputs.size(), n_steps = inputs.size() / n_in;
        expect("STC_register", [&] { manager.STC_register(SLAVE, DcpState::ALIVE, convertToUUID(plan.uuid),
                                                          DcpOpMode::NRT, 1, 0); }, DcpState::CONFIGURATION);
        expect("CFG_scope", [&] { manager.CFG_scope(SLAVE, 1, DcpScope::Run_NonRealTime); });
        expect("CFG_scope", [&] { manager.CFG_scope(SLAVE, 2, DcpScope::Run_NonRealTime); });
        expect("CFG_time_res", [&] { manager.CFG_time_res(SLAVE, plan.numerator, plan.denominator); });
        expect("CFG_steps", [&] { manager.CFG_steps(SLAVE, 2, plan.steps); });
        for (uint16_t pos = 0; pos < n_in; pos++)
            expect("CFG_input", [&] { manager.CFG_input(SLAVE, 1, pos, plan.inputs[pos], DcpDataType::float64); });
        for (uint16_t pos = 0; pos < n_out; pos++)
            expect("CFG_output", [&] { manager.CFG_output(SLAVE, 2, pos, plan.outputs[pos]); });
        expect("CFG_source_network_information",
               [&] { manager.CFG_source_network_information_UDP(SLAVE, 1, LOOPBACK, plan.slave_port); });
        expect("CFG_target_network_information",
               [&] { manager.CFG_target_network_information_UDP(SLAVE, 2, LOOPBACK, plan.master_port); });
        expect("STC_prepare", [&] { manager.STC_prepare(SLAVE, DcpState::CONFIGURATION); }, DcpState::PREPARED);
        expect("STC_configure", [&] { manager.STC_configure(SLAVE, DcpState::PREPARED); }, DcpState::CONFIGURED);
        expect("STC_run", [&] { manager.STC_run(SLAVE, DcpState::CONFIGURED, 0); }, DcpState::SYNCHRONIZED);
        expect("STC_run", [&] { manager.STC_run(SLAVE, DcpState::SYNCHRONIZED, 0); }, DcpState::RUNNING);
        outputs.assign(n_steps * n_out, 0.0);
        for (size_t k = 0; k < n_steps; k++) {
            manager.DAT_input_output(1, reinterpret_cast<uint8_t *>(const_cast<double *>(&inputs[k * n_in])),
                                     n_in * sizeof(double));
            expect("STC_do_step", [&] { manager.STC_do_step(SLAVE, DcpState::RUNNING, plan.steps); },
                   DcpState::COMPUTED);
            size_t had = replies.data_count;
            expect("STC_send_outputs", [&] { manager.STC_send_outputs(SLAVE, DcpState::COMPUTED); },
                   DcpState::RUNNING, had + 1);
            if (replies.last_data.size() != n_out * sizeof(double))
                fail("Data(outputs)", "of " + std::to_string(replies.last_data.size()) + " bytes");
            std::memcpy(&outputs[k * n_out], replies.last_data.data(), replies.last_data.size());
        }
        expect("STC_stop", [&] { manager.STC_stop(SLAVE, DcpState::RUNNING); }, DcpState::STOPPED);
        expect("STC_deregister", [&] { manager.STC_deregister(SLAVE, DcpState::STOPPED); }, DcpState::ALIVE);
    }

private:
    // send a request; wait for its RSP_ack, then (if given) for the state the slave announces and the data count
    void expect(const char *name, const std::function<void()> &send, DcpState state = DcpState::ALIVE,
                size_t data_count = 0) {
        size_t acks = replies.acks + 1;
        bool settles = state != DcpState::ALIVE || std::string(name) == "STC_deregister";
        send();
        if (!replies.wait([&] { return replies.acks >= acks; })) fail(name, "not acknowledged");
        if (settles && !replies.wait([&] { return replies.state == state; })) fail(name, "no state change");
        if (!replies.wait([&] { return replies.data_count >= data_count; })) fail(name, "no outputs");
    }

    [[noreturn]] void fail(const char *name, const std::string &what) {
        std::cerr << "dcplib_nrt_master: " << name << ": " << what << " (DCP error " << unsigned(replies.refusal)
                  << ", slave state " << unsigned(replies.state) << ")" << std::endl;
        std::_Exit(1);
    }

    const Plan &plan;
    UdpDriver driver;
    DcpManagerMaster manager;
    Replies replies;
    std::thread receiving;
};

std::vector<double> read_doubles(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::vector<double> values(bytes.size() / sizeof(double));
    std::memcpy(values.data(), bytes.data(), values.size() * sizeof(double));
    return values;
}

}  // namespace

int main(int argc, char *argv[]) {
    if (argc != 2) {
        std::cerr << "usage: dcplib_nrt_master PLAN" << std::endl;
        return 2;
    }
    Plan plan = read_plan(argv[1]);
    std::vector<double> inputs = read_doubles(plan.inputs_path), outputs;
    {
        Master master(plan);
        master.run(inputs, outputs);
    }
    std::ofstream out(plan.outputs_path, std::ios::binary);
    out.write(reinterpret_cast<const char *>(outputs.data()), outputs.size() * sizeof(double));
    return out ? 0 : 1;
}
