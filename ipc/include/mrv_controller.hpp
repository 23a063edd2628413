// mrv-swarm controllers in C++, header-only, in the style of ARGoS's CCI_Controller: derive from
// mrv::Controller, override step (and init, reset if you need them), and register the class with
// MRV_REGISTER_CONTROLLER(MyController) in one .cpp file; that emits the C ABI of
// mrv_controller.h, which `mrv-agent --controller libmine.so` calls once per tick.
//
//     #include "mrv_controller.hpp"
//     class Still : public mrv::Controller {
//         mrv::Reply step(const mrv::Sample& s) override { return mrv::Reply{}; }
//     };
//     MRV_REGISTER_CONTROLLER(Still)
//
// Build: c++ -std=c++17 -O2 -ffp-contract=off -fvisibility=hidden -shared -fPIC -I ipc/include
// (examples/cpp/CMakeLists.txt does the same with CMake). Hand-written (the C header beneath it
// is generated); docs/your-agent.md, "C and C++", documents both.
//
// An exception thrown from init refuses the run with its what() (mrv-agent exits 2 with it); one
// thrown from step is a failed step: the MRV holds its last valid reply for that tick (held =
// step_error) and the exception's what() is said on stderr with the MRV and the tick.
#ifndef MRV_CONTROLLER_HPP
#define MRV_CONTROLLER_HPP

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>

#include "mrv_controller.h"

namespace mrv {

// What an MRV's controller may be doing (mrv_mode; the world alone sets frozen and parked).
enum class Mode : uint8_t {
    SeesTarget = MRV_MODE_SEES_TARGET,
    FollowsBeacon = MRV_MODE_FOLLOWS_BEACON,
    Blind = MRV_MODE_BLIND,
    Prescribed = MRV_MODE_PRESCRIBED,
    Stopped = MRV_MODE_STOPPED,
    Searching = MRV_MODE_SEARCHING,
};

// A run of bytes in the sample or the inbox (valid during the step only).
struct Bytes {
    const uint8_t* data = nullptr;
    std::size_t size = 0;
    bool empty() const { return size == 0; }
    uint8_t operator[](std::size_t i) const { return data[i]; }
    const uint8_t* begin() const { return data; }
    const uint8_t* end() const { return data + size; }
};

// The run's spec: the MRV, the run's constants, its start, and the scenario's parameters by
// their dotted keys (`control.k1`, as --set spells them).
class Spec {
public:
    explicit Spec(const mrv_controller_spec* raw) : raw_(raw) {}
    uint32_t id() const { return raw_->id; }
    uint32_t mrv_count() const { return raw_->mrv_count; }
    uint64_t ticks() const { return raw_->ticks; }
    double dt() const { return raw_->dt; }
    double max_track_rate() const { return raw_->max_track_rate; }
    uint32_t message_bytes() const { return raw_->message_bytes; }
    std::array<double, 3> pose() const { return {raw_->pose[0], raw_->pose[1], raw_->pose[2]}; }
    std::array<double, 3> estimate() const { return {raw_->estimate[0], raw_->estimate[1], raw_->estimate[2]}; }
    std::array<double, 3> covariance_diagonal() const {
        return {raw_->covariance_diagonal[0], raw_->covariance_diagonal[1], raw_->covariance_diagonal[2]};
    }
    std::string_view scenario_json() const { return raw_->scenario_json; }
    std::string_view run() const { return raw_->run; }
    bool has(const char* key) const { return mrv_param_find(raw_, key) != nullptr; }
    // A number (a boolean as 1 or 0); throws std::invalid_argument naming the key when the
    // scenario has no such number, so that init refuses the run with it.
    double number(const char* key) const {
        const mrv_param* p = mrv_param_find(raw_, key);
        if (!p || !p->is_number) throw std::invalid_argument(std::string("the scenario has no number `") + key + "`");
        return p->number;
    }
    double number(const char* key, double fallback) const { return mrv_param_number(raw_, key, fallback); }
    // The value as text (a string without quotes, a number, true or false); "" when missing.
    std::string_view text(const char* key) const { return mrv_param_text(raw_, key, ""); }
    bool is(const char* key, std::string_view value) const { return text(key) == value; }
    const mrv_controller_spec& raw() const { return *raw_; }

private:
    const mrv_controller_spec* raw_;
};

// One neighbour as the MRV's sensor sees it, and the message it sent (if any reached the MRV).
class Neighbour {
public:
    Neighbour(const mrv_neighbour_obs* obs, const mrv_message* message) : obs_(obs), message_(message) {}
    double range() const { return obs_->range; }
    // `range·cos b` and `range·sin b`: the neighbour's offset ahead and to the left (body frame).
    double ahead() const { return obs_->ahead; }
    double left() const { return obs_->left; }
    uint32_t id() const { return obs_->id; }
    bool beacon() const { return obs_->beacon != 0; }
    Bytes message() const {
        if (!message_ || message_->len == 0) return {};
        return {message_->bytes, message_->len < MRV_MAX_MESSAGE_BYTES ? message_->len : MRV_MAX_MESSAGE_BYTES};
    }
    // The tick the message was sent at (meaningful only when message() is not empty).
    uint64_t message_tick() const { return message_ ? message_->sent_tick : 0; }
    const mrv_neighbour_obs& raw() const { return *obs_; }

private:
    const mrv_neighbour_obs* obs_;
    const mrv_message* message_;
};

// The valid neighbours of a sample, in the range gate's order (nearest first only when more
// were in range than the sample holds).
class Neighbours {
public:
    class iterator {
    public:
        iterator(const Neighbours* all, std::size_t i) : all_(all), i_(i) {}
        Neighbour operator*() const { return (*all_)[i_]; }
        iterator& operator++() { ++i_; return *this; }
        bool operator!=(const iterator& o) const { return i_ != o.i_; }
        bool operator==(const iterator& o) const { return i_ == o.i_; }

    private:
        const Neighbours* all_;
        std::size_t i_;
    };
    Neighbours(const mrv_sensor_sample* s, const mrv_inbox* inbox) : s_(s), inbox_(inbox) {
        n_ = s->n_neighbours < MRV_MAX_NEIGHBOURS ? s->n_neighbours : MRV_MAX_NEIGHBOURS;
    }
    std::size_t size() const { return n_; }
    bool empty() const { return n_ == 0; }
    Neighbour operator[](std::size_t i) const {
        const mrv_message* m = inbox_ && i < inbox_->n_messages ? &inbox_->messages[i] : nullptr;
        return Neighbour(&s_->neighbours[i], m);
    }
    iterator begin() const { return iterator(this, 0); }
    iterator end() const { return iterator(this, n_); }

private:
    const mrv_sensor_sample* s_;
    const mrv_inbox* inbox_;
    std::size_t n_;
};

// A pose (x, y, θ).
struct Pose {
    double x, y, theta;
};

// One tick's sensor sample, read in place (valid during the step only).
class Sample {
public:
    Sample(const mrv_sensor_sample* s, const mrv_inbox* inbox) : s_(s), inbox_(inbox) {}
    uint64_t tick() const { return s_->header.tick; }
    double time() const { return s_->time; }
    bool has_odometry() const { return s_->flags & MRV_SENSOR_ODOMETRY; }
    bool has_fix() const { return s_->flags & MRV_SENSOR_FIX; }
    bool has_fix_position() const { return s_->flags & MRV_SENSOR_FIX_POSITION; }
    bool has_fix_range() const { return s_->flags & MRV_SENSOR_FIX_RANGE; }
    bool target_in_range() const { return s_->flags & MRV_SENSOR_TARGET_IN_RANGE; }
    bool has_truth() const { return s_->flags & MRV_SENSOR_TRUTH; }
    std::array<double, 2> odometry() const { return {s_->odometry[0], s_->odometry[1]}; }
    std::array<double, 2> fix_position() const { return {s_->fix_position[0], s_->fix_position[1]}; }
    double fix_range() const { return s_->fix_range; }
    double fix_heading() const { return s_->fix_heading; }
    Pose truth() const { return {s_->truth[0], s_->truth[1], s_->truth[2]}; }
    Neighbours neighbours() const { return Neighbours(s_, inbox_); }
    // Whether an inbox came with this sample (comms.message_bytes > 0 and it arrived in time).
    bool has_inbox() const { return inbox_ != nullptr; }
    const mrv_sensor_sample& raw() const { return *s_; }

private:
    const mrv_sensor_sample* s_;
    const mrv_inbox* inbox_;
};

// What step returns: the track rates to apply over [t_k, t_{k+1}] and what the world records.
struct Reply {
    std::array<double, 2> track_rates{};
    bool beacon = false;
    Mode mode = Mode::Blind;
    std::array<double, 3> estimate{};
    std::array<double, 6> covariance{};
    double nis = 0.0;
    uint32_t update_dim = 0;
    // The message to the neighbours: its first message_len bytes (at most the spec's
    // message_bytes; a longer one is held as message_too_long).
    std::array<uint8_t, MRV_MAX_MESSAGE_BYTES> message{};
    uint32_t message_len = 0;
    // The controller's declared values this tick (Controller::declare), by the index declare
    // gave them; NaN: none this tick. A mode of its own is set with set_mode(the value declare gave).
    std::array<double, MRV_MAX_VALUES> values = nan_values();

    void set_value(int k, double v) {
        if (k >= 0 && static_cast<std::size_t>(k) < values.size()) values[static_cast<std::size_t>(k)] = v;
    }
    void set_mode(int value) { mode = static_cast<Mode>(value); }

    void set_message(const void* bytes, std::size_t n) {
        message_len = static_cast<uint32_t>(n);
        std::memcpy(message.data(), bytes, n < message.size() ? n : message.size());
    }
    void write(mrv_reply* r) const {
        r->track_rates[0] = track_rates[0];
        r->track_rates[1] = track_rates[1];
        for (int i = 0; i < 3; i++) r->estimate[i] = estimate[i];
        for (int i = 0; i < 6; i++) r->covariance[i] = covariance[i];
        r->nis = nis;
        r->update_dim = update_dim;
        r->beacon = beacon ? 1 : 0;
        r->mode = static_cast<uint8_t>(mode);
        r->message_len = message_len;
        std::memcpy(r->message, message.data(), message.size());
        // mrv-agent set n_values to the declared count.
        for (uint32_t k = 0; k < r->n_values && k < MRV_MAX_VALUES; k++) r->values[k] = values[k];
    }

private:
    static std::array<double, MRV_MAX_VALUES> nan_values() {
        std::array<double, MRV_MAX_VALUES> v;
        v.fill(std::nan(""));
        return v;
    }
};

// What a controller declares of its own, in Controller::declare: values its replies carry
// (Reply::set_value with the index value() returns) and modes (Reply::set_mode with the value
// mode() returns). Names: a-z, 0-9 and _, starting with a letter; mrv-agent checks the rules and
// refuses the run naming what is wrong.
class Declaration {
public:
    explicit Declaration(mrv_declaration* d) : d_(d) {}
    int value(const char* name, const char* unit = "") {
        int k = mrv_declare_value(d_, name, unit);
        if (k < 0) throw std::runtime_error(std::string("cannot declare the value ") + name);
        return k;
    }
    int mode(const char* name) {
        int m = mrv_declare_mode(d_, name);
        if (m < 0) throw std::runtime_error(std::string("cannot declare the mode ") + name);
        return m;
    }

private:
    mrv_declaration* d_;
};

// The base of a controller: made once per MRV and run (init with the spec before the first
// sample), stepped once per tick, destroyed at the end of the run. Under Monte Carlo one
// process serves run after run: each run gets a new controller, made and init'ed with that
// run's spec after the last one was destroyed (mrv_controller_free, then mrv_controller_new).
class Controller {
public:
    virtual ~Controller() = default;
    // ARGoS's Init. Throw (mrv::Refused or any std::exception) to refuse the run.
    virtual void init(const Spec&) {}
    // Values and modes of its own, declared once after init (none by default).
    virtual void declare(Declaration&) {}
    // ARGoS's ControlStep: one tick.
    virtual Reply step(const Sample& sample) = 0;
    // ARGoS's Reset: back to the state right after init. mrv-swarm never resets a controller in
    // place (a restarted MRV, and every run of a warm process, gets a new controller), so only
    // your own code calls it; it is here so that an ARGoS controller ports with its Reset intact.
    virtual void reset() {}
};

// Thrown from init: the run is refused with this reason.
struct Refused : std::runtime_error {
    using std::runtime_error::runtime_error;
};

namespace detail {

struct Holder {
    std::unique_ptr<Controller> controller;
    uint32_t id;
};

template <class C>
void* make(const mrv_controller_spec* spec, char* why, std::size_t why_len) {
    try {
        auto h = std::make_unique<Holder>(Holder{std::make_unique<C>(), spec->id});
        h->controller->init(Spec(spec));
        return h.release();
    } catch (const std::exception& e) {
        std::snprintf(why, why_len, "%s", e.what());
    } catch (...) {
        std::snprintf(why, why_len, "init threw an exception that is not a std::exception");
    }
    return nullptr;
}

inline int32_t step(void* c, const mrv_sensor_sample* s, const mrv_inbox* inbox, mrv_reply* r) {
    auto* h = static_cast<Holder*>(c);
    try {
        h->controller->step(Sample(s, inbox)).write(r);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "mrv-agent: MRV %u, tick %llu: step threw: %s\n", h->id,
                     static_cast<unsigned long long>(s->header.tick), e.what());
    } catch (...) {
        std::fprintf(stderr, "mrv-agent: MRV %u, tick %llu: step threw an exception that is not a std::exception\n",
                     h->id, static_cast<unsigned long long>(s->header.tick));
    }
    return 1;
}

inline void destroy(void* c) { delete static_cast<Holder*>(c); }

inline int32_t declare(void* c, mrv_declaration* d) {
    auto* h = static_cast<Holder*>(c);
    try {
        Declaration decl(d);
        h->controller->declare(decl);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "mrv-agent: MRV %u: declare threw: %s\n", h->id, e.what());
    } catch (...) {
        std::fprintf(stderr, "mrv-agent: MRV %u: declare threw an exception that is not a std::exception\n", h->id);
    }
    return 1;
}

}  // namespace detail
}  // namespace mrv

// Emits the C ABI of mrv_controller.h for the controller class C (once per library).
#define MRV_REGISTER_CONTROLLER(C)                                                                        \
    MRV_CONTROLLER_ABI()                                                                                  \
    extern "C" MRV_EXPORT void* mrv_controller_new(const mrv_controller_spec* spec, char* why, size_t n) { \
        return ::mrv::detail::make<C>(spec, why, n);                                                      \
    }                                                                                                     \
    extern "C" MRV_EXPORT int32_t mrv_controller_step(void* c, const mrv_sensor_sample* s,                \
                                                      const mrv_inbox* inbox, mrv_reply* r) {             \
        return ::mrv::detail::step(c, s, inbox, r);                                                       \
    }                                                                                                     \
    extern "C" MRV_EXPORT void mrv_controller_free(void* c) { ::mrv::detail::destroy(c); }              \
    extern "C" MRV_EXPORT int32_t mrv_controller_declare(void* c, mrv_declaration* d) {                   \
        return ::mrv::detail::declare(c, d);                                                              \
    }

#endif  // MRV_CONTROLLER_HPP
