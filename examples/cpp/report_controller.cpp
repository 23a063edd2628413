// The report's controller in C++ with the header-only wrapper (ipc/include/mrv_controller.hpp):
// the potential-gradient law (Eqs. 37, 40), the attractive and repulsive potentials
// (Eqs. 41-45), the Fig. 9 can-see / can't-see rule and the relay cooperation, in truth mode.
// The same operations in the same order as examples/c/report_controller.c and the Rust agent
// (agents/src/{controller,cooperation,potential,relay}.rs), so a run writes the bytes of
// `swarm sim`:
//
//     cmake -S examples/cpp -B build/cpp && cmake --build build/cpp
//     swarm run fig10 --variant cooperation --controller build/cpp/libreport_controller.so
//
// Built with -DREPORT_TELEMETRY it also puts its own state in the results (docs/your-agent.md,
// "Values and modes of your own"): the range to its nearest neighbour, `nearest` [m], every tick
// (swarm export RUN --telemetry). Without it the run is byte for byte `swarm sim`'s.
#include <cmath>
#include <vector>

#include "mrv_controller.hpp"

namespace {

constexpr double PI = 3.141592653589793;
constexpr double TAU = 6.283185307179586;
constexpr double GRADIENT_SINGULAR = 1e-12;      // controller.rs
constexpr double ATTRACTOR_SINGULAR_SQ = 1e-12;  // potential.rs
constexpr double COINCIDENT = 1e-9;              // potential.rs
constexpr int MAX_HOPS = 254;                    // relay.rs

struct Gradient {
    double x = 0.0, y = 0.0, z = 0.0;
    Gradient& operator+=(const Gradient& o) {
        x += o.x;
        y += o.y;
        z += o.z;
        return *this;
    }
};

// An angle in (-pi, pi] (model/src/angles.rs).
double wrap_angle(double a) {
    if (-PI < a && a <= PI) return a;
    double once = a > PI ? a - TAU : a + TAU;
    if (-PI < once && once <= PI) return once;
    if (!std::isfinite(a)) return a;
    double r = std::fmod(a, TAU);  // Rust's rem_euclid
    if (r < 0.0) r += TAU;
    return r > PI ? r - TAU : r;
}

// model/src/atan.rs: the bounds of its three reductions and its series, operation for operation.
double atan2_batched(double y, double x) {
    static const double series[9] = {1.0 / 19.0, 1.0 / 17.0, 1.0 / 15.0, 1.0 / 13.0, 1.0 / 11.0,
                                     1.0 / 9.0,  1.0 / 7.0,  1.0 / 5.0,  1.0 / 3.0};
    double ax = std::fabs(x), ay = std::fabs(y);
    bool swap = ay > ax;
    double num = swap ? ax : ay, den = swap ? ay : ax;
    double t = den == 0.0 ? 0.0 : num / den;
    double c = 1.0, atan_c = PI / 4.0;
    if (t <= 0.198912367379658) {
        c = 0.0, atan_c = 0.0;
    } else if (t <= 0.6681786379192989) {
        c = 0.41421356237309505, atan_c = PI / 8.0;
    }
    double z = (t - c) / (1.0 + t * c);
    double z2 = z * z;
    double p = -1.0 / 21.0;
    for (int k = 0; k < 9; k++) p = p * z2 + (k % 2 == 0 ? series[k] : -series[k]);
    double a = atan_c + (z - z * z2 * p);
    if (swap) a = PI / 2.0 - a;
    if (std::copysign(1.0, x) < 0.0) a = PI - a;
    return std::copysign(a, y);
}

// Eq. 43: gradient of the attractive potential for an attractor at offset (dx, dy).
Gradient attractive_gradient(double dx, double dy, double alpha, double k1, double k2) {
    double rho2 = dx * dx + dy * dy;
    if (rho2 < ATTRACTOR_SINGULAR_SQ) return {-k1 * dx, -k1 * dy, 0.0};
    double a = k2 * alpha / rho2;
    return {-k1 * dx + a * dy, -k1 * dy - a * dx, -k2 * alpha};
}

class ReportController : public mrv::Controller {
public:
    void init(const mrv::Spec& spec) override {
        if (!spec.is("measurement", "truth"))
            throw mrv::Refused("examples/cpp/report_controller.cpp runs truth mode only; the scenario's measurement is `" +
                               std::string(spec.text("measurement")) + "`");
        if (!spec.is("control.search", "none") || !spec.is("control.safety", "none"))
            throw mrv::Refused("examples/cpp/report_controller.cpp is the report's law: control.search and control.safety must be `none`");
        k1_ = spec.number("control.k1"), k2_ = spec.number("control.k2");
        k3_ = spec.number("control.k3"), k4_ = spec.number("control.k4");
        r0_ = spec.number("control.r0"), rhat_min_ = spec.number("control.rhat_min");
        gamma_ = spec.number("control.gamma"), stop_radius_ = spec.number("control.stop_radius");
        track_base_ = spec.number("vehicle.track_base");
        radius_right_ = spec.number("vehicle.track_radius_right");
        radius_left_ = spec.number("vehicle.track_radius_left");
        // control.repulsion_model = "contact" measures r̂ from surface to surface (r − 2·r_b).
        rb_ = spec.number("vehicle.body_radius") * (spec.is("control.repulsion_model", "contact") ? 2.0 : 1.0);
        for (int i = 0; i < 2; i++) {
            std::string k = "[" + std::to_string(i) + "]";
            rates_[i] = spec.number(("control.prescribed_rates" + k).c_str());
            slope_[i] = spec.number(("control.prescribed_slope" + k).c_str());
        }
        relay_ = spec.is("control.cooperation", "relay");
        cooperation_ = relay_ || spec.is("control.cooperation", "true");
        nearest_ = spec.is("control.beacon_rule", "nearest");
        repulsion_ = spec.is("control.repulsion", "true");
        prescribed_ = spec.is("control.law", "prescribed");
        libm_atan2_ = spec.is("control.atan2", "libm");
    }

#ifdef REPORT_TELEMETRY
    void declare(mrv::Declaration& d) override { nearest_value_ = d.value("nearest", "m"); }
#endif

    mrv::Reply step(const mrv::Sample& s) override {
        mrv::Reply r = act(s);
#ifdef REPORT_TELEMETRY
        double nearest = std::nan("");
        for (mrv::Neighbour n : s.neighbours())
            if (!(n.range() >= nearest)) nearest = n.range();
        r.set_value(nearest_value_, nearest);
#endif
        return r;
    }

private:
    mrv::Reply act(const mrv::Sample& s) {
        mrv::Reply r;
        if (!s.has_truth()) return r;  // no pose to act on: stand still
        mrv::Pose p = s.truth();
        bool sees = s.target_in_range();
        if (prescribed_) {
            r.track_rates = {rates_[0] + slope_[0] * s.time(), rates_[1] + slope_[1] * s.time()};
            r.mode = mrv::Mode::Prescribed;
        } else {
            mrv::Neighbours all = s.neighbours();
            follow_.assign(all.size(), 0);
            for (std::size_t i = 0; i < all.size(); i++) follow_[i] = all[i].beacon();
            if (relay_) relay_view(sees, all, r);
            Gradient d;
            r.mode = potential_gradient(p, sees, all, d);
            if (r.mode != mrv::Mode::Blind) r.track_rates = track_rates(p.theta, d);
        }
        r.beacon = sees;
        r.estimate = {p.x, p.y, p.theta};
        return r;
    }

    double angle_of(double y, double x) const { return libm_atan2_ ? std::atan2(y, x) : atan2_batched(y, x); }

    // Body-frame bearing of a neighbour in (-pi, pi].
    double bearing(double ahead, double left) const {
        double b = angle_of(left, ahead);
        return b == -PI ? PI : b;
    }

    // Eq. 45 (second row corrected): gradient of the repulsive potential of a neighbour.
    Gradient repulsive_gradient(double dx, double dy, double r, double beta) const {
        if (!(r < rb_ + r0_) || r < COINCIDENT) return {};
        double rhat = r - rb_;
        double inv_rhat = 1.0 / (rhat_min_ > rhat ? rhat_min_ : rhat);
        double inv_r = 1.0 / r;
        double radial = k3_ * (inv_rhat - 1.0 / r0_) * inv_rhat * inv_rhat * inv_r;
        double tangential = k4_ * beta * inv_r * inv_r;
        return {radial * dx + tangential * dy, radial * dy - tangential * dx, -k4_ * beta};
    }

    // The attraction of neighbour n (its beacon, or the least hop count).
    Gradient toward(const mrv::Neighbour& n, double sn, double c) const {
        double dx = c * n.ahead() - sn * n.left(), dy = sn * n.ahead() + c * n.left();
        return attractive_gradient(dx, dy, bearing(n.ahead(), n.left()), k1_, k2_);
    }

    // Fig. 9: the gradient of the MRV's potential and what the MRV is doing.
    mrv::Mode potential_gradient(const mrv::Pose& p, bool sees, const mrv::Neighbours& all, Gradient& sum) const {
        mrv::Mode mode;
        bool any = false;
        for (uint8_t f : follow_) any = any || f;
        if (sees) {
            if (stop_radius_ > 0.0 && std::hypot(p.x, p.y) < stop_radius_) {
                mode = mrv::Mode::Stopped;
            } else {
                double dx = 0.0 - p.x, dy = 0.0 - p.y;
                double alpha = wrap_angle(angle_of(dy, dx) - p.theta);
                sum += attractive_gradient(dx, dy, alpha, k1_, k2_);
                mode = mrv::Mode::SeesTarget;
            }
        } else if (cooperation_ && any) {
            double sn = std::sin(p.theta), c = std::cos(p.theta);
            std::size_t nearest = all.size();
            for (std::size_t i = 0; i < all.size(); i++) {
                if (!follow_[i]) continue;
                if (!nearest_) {
                    sum += toward(all[i], sn, c);
                } else if (nearest == all.size() || all[i].range() < all[nearest].range()) {
                    nearest = i;
                }
            }
            if (nearest_) sum += toward(all[nearest], sn, c);
            mode = mrv::Mode::FollowsBeacon;
        } else {
            return mrv::Mode::Blind;
        }
        if (repulsion_) {
            double reach = rb_ + r0_, sn = std::sin(p.theta), c = std::cos(p.theta);
            for (mrv::Neighbour n : all) {
                double r = n.range();
                if (!(r < reach)) continue;
                double dx = c * n.ahead() - sn * n.left(), dy = sn * n.ahead() + c * n.left();
                sum += repulsive_gradient(dx, dy, r, wrap_angle(bearing(n.ahead(), n.left()) - PI));
            }
        }
        return mode;
    }

    // Eqs. 37 and 40: track rates down the gradient, closed form.
    std::array<double, 2> track_rates(double theta, const Gradient& d) const {
        double norm = std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
        if (!(norm >= GRADIENT_SINGULAR) || !std::isfinite(norm) || !std::isfinite(theta)) return {0.0, 0.0};
        double s = std::sin(theta), c = std::cos(theta);
        double along = c * d.x + s * d.y;
        double turn = 0.5 * track_base_ * d.z;
        double scale = -gamma_ / norm;
        return {scale * (along + turn) / radius_right_, scale * (along - turn) / radius_left_};
    }

    // agents/src/relay.rs: a heard beacon is hop 0, else a message's first byte; a blind MRV
    // follows the least hop count heard and sends it plus one, a seeing MRV sends 0.
    void relay_view(bool sees, const mrv::Neighbours& all, mrv::Reply& r) {
        hops_.assign(all.size(), -1);
        int least = -1;
        for (std::size_t i = 0; i < all.size(); i++) {
            mrv::Bytes m = all[i].message();
            hops_[i] = all[i].beacon() ? 0 : m.empty() ? -1 : m[0];
            if (hops_[i] >= 0 && (least < 0 || hops_[i] < least)) least = hops_[i];
        }
        if (sees) {
            uint8_t zero = 0;
            r.set_message(&zero, 1);
            return;
        }
        if (least < 0) return;
        for (std::size_t i = 0; i < all.size(); i++) follow_[i] = hops_[i] == least;
        uint8_t hop = static_cast<uint8_t>(least + 1 < MAX_HOPS ? least + 1 : MAX_HOPS);
        r.set_message(&hop, 1);
    }

    double k1_ = 0, k2_ = 0, k3_ = 0, k4_ = 0, rb_ = 0, r0_ = 0, rhat_min_ = 0, gamma_ = 0, stop_radius_ = 0;
    double track_base_ = 0, radius_right_ = 0, radius_left_ = 0;
    double rates_[2] = {0, 0}, slope_[2] = {0, 0};
    bool cooperation_ = false, relay_ = false, nearest_ = false, repulsion_ = false, prescribed_ = false,
         libm_atan2_ = false;
    // Per tick, kept to spare an allocation per step.
    std::vector<uint8_t> follow_;
    std::vector<int> hops_;
    // REPORT_TELEMETRY: the index of `nearest` among the declared values.
    int nearest_value_ = -1;
};

}  // namespace

MRV_REGISTER_CONTROLLER(ReportController)
