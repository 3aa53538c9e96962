// Tactus's harness around KUKA's FRI Client SDK 1.15 (the SDK itself is the vendored zip
// beside this file, unmodified; this file is Tactus's own, not KUKA's). It runs one
// message through the SDK's own code and prints the result, for fri/tests/sdk.rs:
//
//   harness encode-command   text → the SDK's CommandMessageEncoder  → hex
//   harness decode-monitor   hex  → the SDK's MonitoringMessageDecoder → text
//   harness encode-monitor   text → nanopb's pb_encode, the SDK's tables and callbacks → hex
//   harness decode-command   hex  → nanopb's pb_decode, the SDK's tables and callbacks → text
//
// The SDK has no monitoring encoder or command decoder (a client needs neither); those two
// use the same generated field tables (FRIMessages.pb.c) and joint-vector callbacks
// (pb_frimessages_callbacks.c) the SDK's encoder and decoder are built on.
//
// Text: one field a line, "<key> <values...>", keys as in print_* below. A decoding
// error prints "error <nanopb's reason>" and exits 1.

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "friCommandMessageEncoder.h"
#include "friMonitoringMessageDecoder.h"
#include "pb_decode.h"
#include "pb_encode.h"

using namespace KUKA::FRI;

static const int N = 7;

static std::string hex(const unsigned char* b, int n) {
    static const char* d = "0123456789abcdef";
    std::string s;
    for (int i = 0; i < n; i++) {
        s += d[b[i] >> 4];
        s += d[b[i] & 15];
    }
    return s;
}

static std::vector<unsigned char> unhex(const std::string& s) {
    std::vector<unsigned char> out;
    for (size_t i = 0; i + 1 < s.size(); i += 2) out.push_back((unsigned char)strtoul(s.substr(i, 2).c_str(), 0, 16));
    return out;
}

static void print_values(const char* key, const double* v, int n) {
    printf("%s", key);
    for (int i = 0; i < n; i++) printf(" %.17g", v[i]);
    printf("\n");
}

// key → values, in the order given.
struct Lines {
    std::vector<std::pair<std::string, std::vector<double>>> lines;
    const std::vector<double>* get(const char* key) const {
        for (auto& l : lines)
            if (l.first == key) return &l.second;
        return nullptr;
    }
};

static Lines read_lines() {
    Lines out;
    std::string line;
    while (std::getline(std::cin, line)) {
        std::istringstream in(line);
        std::string key;
        if (!(in >> key)) continue;
        std::vector<double> v;
        std::string tok;
        while (in >> tok) v.push_back(strtod(tok.c_str(), 0));
        out.lines.push_back({key, v});
    }
    return out;
}

static void set_values(const Lines& l, const char* key, pb_callback_t& field, bool& has) {
    if (auto v = l.get(key)) {
        has = true;
        memcpy(((tRepeatedDoubleArguments*)field.arg)->value, v->data(), N * sizeof(double));
    }
}

static int encode_command() {
    Lines l = read_lines();
    FRICommandMessage m;
    CommandMessageEncoder enc(&m, N);
    auto h = l.get("header");
    m.header.messageIdentifier = (uint32_t)(*h)[0];
    m.header.sequenceCounter = (uint32_t)(*h)[1];
    m.header.reflectedSequenceCounter = (uint32_t)(*h)[2];
    // As LBRCommand::setJointPosition / setTorque / setWrench do.
    set_values(l, "position", m.commandData.jointPosition.value, m.commandData.has_jointPosition);
    set_values(l, "torque", m.commandData.jointTorque.value, m.commandData.has_jointTorque);
    if (auto w = l.get("wrench")) {
        m.commandData.has_cartesianWrenchFeedForward = true;
        memcpy(m.commandData.cartesianWrenchFeedForward.element, w->data(), 6 * sizeof(double));
    }
    m.has_commandData =
        m.commandData.has_jointPosition || m.commandData.has_jointTorque || m.commandData.has_cartesianWrenchFeedForward;
    char buf[FRI_COMMAND_MSG_MAX_SIZE];
    int size = FRI_COMMAND_MSG_MAX_SIZE;
    if (!enc.encode(buf, size)) return 1;
    printf("%s\n", hex((unsigned char*)buf, size).c_str());
    return 0;
}

static double* values_of(pb_callback_t& f) { return ((tRepeatedDoubleArguments*)f.arg)->value; }

static void print_monitor(FRIMonitoringMessage& m) {
    printf("header %u %u %u\n", m.header.messageIdentifier, m.header.sequenceCounter, m.header.reflectedSequenceCounter);
    if (m.has_connectionInfo) {
        printf("connection %d %d\n", (int)m.connectionInfo.sessionState, (int)m.connectionInfo.quality);
        if (m.connectionInfo.has_sendPeriod) printf("send_period %u\n", m.connectionInfo.sendPeriod);
        if (m.connectionInfo.has_receiveMultiplier) printf("receive_multiplier %u\n", m.connectionInfo.receiveMultiplier);
    }
    if (m.has_robotInfo) {
        RobotInfo& r = m.robotInfo;
        if (r.has_numberOfJoints) printf("joints %d\n", r.numberOfJoints);
        if (r.has_safetyState) printf("safety %d\n", (int)r.safetyState);
        if (r.has_operationMode) printf("operation_mode %d\n", (int)r.operationMode);
        if (r.has_controlMode) printf("control_mode %d\n", (int)r.controlMode);
        tRepeatedIntArguments* d = (tRepeatedIntArguments*)r.driveState.arg;
        printf("drive");
        for (int i = 0; i < N; i++) printf(" %lld", (long long)d->value[i]);
        printf("\n");
    }
    if (m.has_monitorData) {
        MessageMonitorData& d = m.monitorData;
        if (d.has_measuredJointPosition) print_values("measured_position", values_of(d.measuredJointPosition.value), N);
        if (d.has_measuredTorque) print_values("measured_torque", values_of(d.measuredTorque.value), N);
        if (d.has_commandedJointPosition)
            print_values("commanded_position", values_of(d.commandedJointPosition.value), N);
        if (d.has_commandedTorque) print_values("commanded_torque", values_of(d.commandedTorque.value), N);
        if (d.has_externalTorque) print_values("external_torque", values_of(d.externalTorque.value), N);
        if (d.has_timestamp) printf("timestamp %u %u\n", d.timestamp.sec, d.timestamp.nanosec);
    }
    if (m.has_ipoData) {
        MessageIpoData& p = m.ipoData;
        if (p.has_jointPosition) print_values("ipo_position", values_of(p.jointPosition.value), N);
        if (p.has_clientCommandMode) printf("client_command_mode %d\n", (int)p.clientCommandMode);
        if (p.has_overlayType) printf("overlay_type %d\n", (int)p.overlayType);
        if (p.has_trackingPerformance) printf("tracking_performance %.17g\n", p.trackingPerformance);
    }
}

static int decode_monitor() {
    std::string line;
    std::getline(std::cin, line);
    std::vector<unsigned char> b = unhex(line);
    FRIMonitoringMessage m;
    MonitoringMessageDecoder dec(&m, N);
    // The decoder prints nanopb's reason itself on failure.
    if (!dec.decode((char*)b.data(), (int)b.size())) {
        printf("error\n");
        return 1;
    }
    print_monitor(m);
    return 0;
}

static int encode_monitor() {
    Lines l = read_lines();
    FRIMonitoringMessage m;
    memset(&m, 0, sizeof m);
    tRepeatedDoubleArguments q, tau, qcmd, taucmd, ext, ipo;
    tRepeatedIntArguments drive;
    map_repeatedDouble(FRI_MANAGER_NANOPB_ENCODE, N, &m.monitorData.measuredJointPosition.value, &q);
    map_repeatedDouble(FRI_MANAGER_NANOPB_ENCODE, N, &m.monitorData.measuredTorque.value, &tau);
    map_repeatedDouble(FRI_MANAGER_NANOPB_ENCODE, N, &m.monitorData.commandedJointPosition.value, &qcmd);
    map_repeatedDouble(FRI_MANAGER_NANOPB_ENCODE, N, &m.monitorData.commandedTorque.value, &taucmd);
    map_repeatedDouble(FRI_MANAGER_NANOPB_ENCODE, N, &m.monitorData.externalTorque.value, &ext);
    map_repeatedDouble(FRI_MANAGER_NANOPB_ENCODE, N, &m.ipoData.jointPosition.value, &ipo);
    map_repeatedInt(FRI_MANAGER_NANOPB_ENCODE, N, &m.robotInfo.driveState, &drive);
    memset(drive.value, 0, N * sizeof(int64_t));
    auto h = l.get("header");
    m.header.messageIdentifier = (uint32_t)(*h)[0];
    m.header.sequenceCounter = (uint32_t)(*h)[1];
    m.header.reflectedSequenceCounter = (uint32_t)(*h)[2];
    if (auto c = l.get("connection")) {
        m.has_connectionInfo = true;
        m.connectionInfo.sessionState = (FRISessionState)(int)(*c)[0];
        m.connectionInfo.quality = (FRIConnectionQuality)(int)(*c)[1];
    }
    if (auto v = l.get("send_period")) {
        m.connectionInfo.has_sendPeriod = true;
        m.connectionInfo.sendPeriod = (uint32_t)(*v)[0];
    }
    if (auto v = l.get("receive_multiplier")) {
        m.connectionInfo.has_receiveMultiplier = true;
        m.connectionInfo.receiveMultiplier = (uint32_t)(*v)[0];
    }
    if (auto d = l.get("drive")) {
        m.has_robotInfo = true;
        for (int i = 0; i < N; i++) drive.value[i] = (int64_t)(*d)[i];
    }
    if (auto v = l.get("joints")) {
        m.has_robotInfo = m.robotInfo.has_numberOfJoints = true;
        m.robotInfo.numberOfJoints = (int32_t)(*v)[0];
    }
    if (auto v = l.get("safety")) {
        m.has_robotInfo = m.robotInfo.has_safetyState = true;
        m.robotInfo.safetyState = (SafetyState)(int)(*v)[0];
    }
    if (auto v = l.get("operation_mode")) {
        m.has_robotInfo = m.robotInfo.has_operationMode = true;
        m.robotInfo.operationMode = (OperationMode)(int)(*v)[0];
    }
    if (auto v = l.get("control_mode")) {
        m.has_robotInfo = m.robotInfo.has_controlMode = true;
        m.robotInfo.controlMode = (ControlMode)(int)(*v)[0];
    }
    MessageMonitorData& d = m.monitorData;
    set_values(l, "measured_position", d.measuredJointPosition.value, d.has_measuredJointPosition);
    set_values(l, "measured_torque", d.measuredTorque.value, d.has_measuredTorque);
    set_values(l, "commanded_position", d.commandedJointPosition.value, d.has_commandedJointPosition);
    set_values(l, "commanded_torque", d.commandedTorque.value, d.has_commandedTorque);
    set_values(l, "external_torque", d.externalTorque.value, d.has_externalTorque);
    if (auto t = l.get("timestamp")) {
        d.has_timestamp = true;
        d.timestamp.sec = (uint32_t)(*t)[0];
        d.timestamp.nanosec = (uint32_t)(*t)[1];
    }
    m.has_monitorData = d.has_measuredJointPosition || d.has_measuredTorque || d.has_commandedJointPosition ||
                        d.has_commandedTorque || d.has_externalTorque || d.has_timestamp;
    MessageIpoData& p = m.ipoData;
    set_values(l, "ipo_position", p.jointPosition.value, p.has_jointPosition);
    if (auto v = l.get("client_command_mode")) {
        p.has_clientCommandMode = true;
        p.clientCommandMode = (ClientCommandMode)(int)(*v)[0];
    }
    if (auto v = l.get("overlay_type")) {
        p.has_overlayType = true;
        p.overlayType = (OverlayType)(int)(*v)[0];
    }
    if (auto v = l.get("tracking_performance")) {
        p.has_trackingPerformance = true;
        p.trackingPerformance = (*v)[0];
    }
    m.has_ipoData = p.has_jointPosition || p.has_clientCommandMode || p.has_overlayType || p.has_trackingPerformance;
    unsigned char buf[FRI_MONITOR_MSG_MAX_SIZE];
    pb_ostream_t out = pb_ostream_from_buffer(buf, sizeof buf);
    if (!pb_encode(&out, FRIMonitoringMessage_fields, &m)) {
        printf("error %s\n", PB_GET_ERROR(&out));
        return 1;
    }
    printf("%s\n", hex(buf, (int)out.bytes_written).c_str());
    return 0;
}

static int decode_command() {
    std::string line;
    std::getline(std::cin, line);
    std::vector<unsigned char> b = unhex(line);
    FRICommandMessage m;
    memset(&m, 0, sizeof m);
    tRepeatedDoubleArguments pos, tq;
    map_repeatedDouble(FRI_MANAGER_NANOPB_DECODE, N, &m.commandData.jointPosition.value, &pos);
    map_repeatedDouble(FRI_MANAGER_NANOPB_DECODE, N, &m.commandData.jointTorque.value, &tq);
    pb_istream_t in = pb_istream_from_buffer(b.data(), b.size());
    if (!pb_decode(&in, FRICommandMessage_fields, &m)) {
        printf("error %s\n", PB_GET_ERROR(&in));
        return 1;
    }
    printf("header %u %u %u\n", m.header.messageIdentifier, m.header.sequenceCounter, m.header.reflectedSequenceCounter);
    if (m.has_commandData) {
        if (m.commandData.has_jointPosition) print_values("position", pos.value, N);
        if (m.commandData.has_jointTorque) print_values("torque", tq.value, N);
        if (m.commandData.has_cartesianWrenchFeedForward)
            print_values("wrench", m.commandData.cartesianWrenchFeedForward.element,
                         (int)m.commandData.cartesianWrenchFeedForward.element_count);
    }
    return 0;
}

int main(int argc, char** argv) {
    std::string mode = argc > 1 ? argv[1] : "";
    if (mode == "encode-command") return encode_command();
    if (mode == "decode-monitor") return decode_monitor();
    if (mode == "encode-monitor") return encode_monitor();
    if (mode == "decode-command") return decode_command();
    fprintf(stderr, "usage: harness encode-command|decode-monitor|encode-monitor|decode-command\n");
    return 2;
}
