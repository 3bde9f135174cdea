// The registry of the ISA translation units (src/isa/) and the start-up state read from the
// environment: which ISA traces (BBH_ISA, set_isa) and whether packets are on (BBH_PACKETS,
// set_packets).
#include "cpu_isa.h"

#include <atomic>
#include <cctype>
#include <cstdlib>
#include <cstring>
#include <string>

namespace bbh {

namespace {

const IsaEntry& isa_entry(Isa isa) {
    static const IsaEntry table[kIsaCount] = {
        {"scalar", bbh_isa::trace_range_scalar, bbh_isa::trace_packet_scalar, bbh_isa::article_range_scalar, bbh_isa::traces_scalar, bbh_isa::compiler_scalar},
        {"default", bbh_isa::trace_range_default, bbh_isa::trace_packet_default, bbh_isa::article_range_default, bbh_isa::traces_default, bbh_isa::compiler_default},
#ifdef BBH_WITH_AVX
        {"avx2", bbh_isa::trace_range_avx2, bbh_isa::trace_packet_avx2, bbh_isa::article_range_avx2, bbh_isa::traces_avx2, bbh_isa::compiler_avx2},
        {"avx512", bbh_isa::trace_range_avx512, bbh_isa::trace_packet_avx512, bbh_isa::article_range_avx512, bbh_isa::traces_avx512, bbh_isa::compiler_avx512},
#else
        {"avx2", nullptr, nullptr, nullptr, nullptr, nullptr},
        {"avx512", nullptr, nullptr, nullptr, nullptr, nullptr},
#endif
    };
    return table[int(isa)];
}

bool cpu_has(Isa isa) {
#if defined(BBH_WITH_AVX) && (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
    __builtin_cpu_init();
    const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && __builtin_cpu_supports("popcnt");
    if (isa == Isa::Avx2) return avx2;
    if (isa == Isa::Avx512)
        return avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
               __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq");
#endif
    return isa == Isa::Scalar || isa == Isa::Default;
}

std::string& env_problem() {
    static std::string problem;
    return problem;
}

std::atomic<int>& isa_state() {
    static std::atomic<int> state{[] {
        Isa isa = best_isa();
        const char* env = std::getenv("BBH_ISA");
        Isa forced;
        if (env && *env) {
            if (!isa_from_name(env, forced)) {
                env_problem() += std::string("BBH_ISA='") + env + "': unknown instruction set (expected one of "
                                 "scalar, default, avx2, avx512); ";
            } else if (!isa_supported(forced)) {
                env_problem() += std::string("BBH_ISA='") + env + "': not supported by this CPU or build; ";
            } else {
                isa = forced;
            }
        }
        return int(isa);
    }()};
    return state;
}

// BBH_PACKETS as a switch: 1/true/on/yes or 0/false/off/no (any case); -1 for anything else.
int parse_switch(const char* text) {
    std::string w;
    for (const char* c = text; *c; ++c) w += char(std::tolower(static_cast<unsigned char>(*c)));
    for (const char* on : {"1", "true", "on", "yes"})
        if (w == on) return 1;
    for (const char* off : {"0", "false", "off", "no"})
        if (w == off) return 0;
    return -1;
}

std::atomic<bool>& packets_state() {
    static std::atomic<bool> state{[] {
        const char* env = std::getenv("BBH_PACKETS");
        if (!env || !*env) return true;
        const int on = parse_switch(env);
        if (on < 0) {
            env_problem() += std::string("BBH_PACKETS='") + env + "': expected 0 or 1 (or false/true, off/on, "
                             "no/yes); ";
            return true;
        }
        return on == 1;
    }()};
    return state;
}

}  // namespace

const char* isa_name(Isa isa) { return isa_entry(isa).name; }

bool isa_from_name(const char* name, Isa& isa) {
    for (int k = 0; k < kIsaCount; ++k)
        if (std::strcmp(name, isa_entry(Isa(k)).name) == 0) { isa = Isa(k); return true; }
    return false;
}

bool isa_supported(Isa isa) { return isa_entry(isa).trace != nullptr && cpu_has(isa); }

Isa best_isa() {
    for (int k = kIsaCount - 1; k > 0; --k)
        if (isa_supported(Isa(k))) return Isa(k);
    return Isa::Default;
}

Isa current_isa() { return Isa(isa_state().load(std::memory_order_relaxed)); }

bool set_isa(Isa isa) {
    if (!isa_supported(isa)) return false;
    isa_state().store(int(isa), std::memory_order_relaxed);
    return true;
}

const IsaEntry& isa_for(int traversal) {
    const IsaEntry& e = isa_entry(current_isa());
    return e.traces(traversal) ? e : isa_entry(Isa::Default);
}

const IsaEntry& current_isa_entry() { return isa_entry(current_isa()); }

const char* isa_compiler() { return isa_entry(current_isa()).compiler(); }

bool packets_enabled() { return packets_state().load(std::memory_order_relaxed); }
void set_packets(bool enabled) { packets_state().store(enabled, std::memory_order_relaxed); }

namespace {
std::atomic<bool> g_interval_packets{true};
}  // namespace
bool interval_packets_enabled() { return g_interval_packets.load(std::memory_order_relaxed); }
void set_interval_packets(bool enabled) { g_interval_packets.store(enabled, std::memory_order_relaxed); }

const char* environment_problem() {
    isa_state();
    packets_state();
    static const std::string text = [] {
        std::string p = env_problem();
        return p.size() >= 2 ? p.substr(0, p.size() - 2) : p;  // without the last "; "
    }();
    return text.c_str();
}

}  // namespace bbh
