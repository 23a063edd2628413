/*
 * The report's controller as a C library for `mrv-agent --controller`: the potential-gradient
 * law (Eqs. 37, 40), the attractive and repulsive potentials (Eqs. 41-45) and the Fig. 9
 * can-see / can't-see rule, in truth mode, with the relay cooperation of docs/beyond-the-report.md.
 *
 * It mirrors agents/src/{controller,cooperation,potential,relay}.rs operation for operation, as
 * examples/python/report_agent.py does (the same IEEE additions and products in the same order,
 * libm's sin, cos, sqrt and hypot, and the bearings' atan2 of model/src/atan.rs, or libm's
 * under `control.atan2 = "libm"`), so a run of it writes the same bytes as `swarm sim`:
 *
 *     cc -O2 -ffp-contract=off -shared -fPIC -I ipc/include -o libreport.so \
 *         examples/c/report_controller.c -lm
 *     swarm run fig10 --variant cooperation --controller ./libreport.so
 *
 * -ffp-contract=off: a fused multiply-add rounds once where the Rust agent rounds twice.
 * The filter (Eqs. 11-26) is not here: another measurement mode than truth is refused.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mrv_controller.h"

MRV_CONTROLLER_ABI()

#define PI 3.141592653589793
#define TAU 6.283185307179586
#define GRADIENT_SINGULAR 1e-12     /* controller.rs */
#define ATTRACTOR_SINGULAR_SQ 1e-12 /* potential.rs */
#define COINCIDENT 1e-9             /* potential.rs */
#define MAX_HOPS 254                /* relay.rs */

struct report {
    double k1, k2, k3, k4, rb, r0, rhat_min, gamma, stop_radius;
    double track_base, radius_right, radius_left;
    double rates[2], slope[2];
    int cooperation, relay, nearest, repulsion, prescribed, libm_atan2;
};

struct grad {
    double x, y, z;
};

/* An angle in (-pi, pi] (model/src/angles.rs). */
static double wrap_angle(double a) {
    if (-PI < a && a <= PI) return a;
    double once = a > PI ? a - TAU : a + TAU;
    if (-PI < once && once <= PI) return once;
    if (!isfinite(a)) return a;
    double r = fmod(a, TAU); /* Rust's rem_euclid */
    if (r < 0.0) r += TAU;
    return r > PI ? r - TAU : r;
}

/* model/src/atan.rs: the bounds of its three reductions and its series, operation for operation. */
static double atan2_batched(double y, double x) {
    static const double series[9] = {1.0 / 19.0, 1.0 / 17.0, 1.0 / 15.0, 1.0 / 13.0, 1.0 / 11.0,
                                     1.0 / 9.0,  1.0 / 7.0,  1.0 / 5.0,  1.0 / 3.0};
    double ax = fabs(x), ay = fabs(y);
    int swap = ay > ax;
    double num = swap ? ax : ay, den = swap ? ay : ax;
    double t = den == 0.0 ? 0.0 : num / den;
    double c, atan_c;
    if (t <= 0.198912367379658) {
        c = 0.0, atan_c = 0.0;
    } else if (t <= 0.6681786379192989) {
        c = 0.41421356237309505, atan_c = PI / 8.0;
    } else {
        c = 1.0, atan_c = PI / 4.0;
    }
    double z = (t - c) / (1.0 + t * c);
    double z2 = z * z;
    double p = -1.0 / 21.0;
    for (int k = 0; k < 9; k++) p = p * z2 + (k % 2 == 0 ? series[k] : -series[k]);
    double a = atan_c + (z - z * z2 * p);
    if (swap) a = PI / 2.0 - a;
    if (copysign(1.0, x) < 0.0) a = PI - a;
    return copysign(a, y);
}

static double angle_of(const struct report* g, double y, double x) {
    return g->libm_atan2 ? atan2(y, x) : atan2_batched(y, x);
}

/* Body-frame bearing of a neighbour in (-pi, pi]. */
static double bearing(const struct report* g, double ahead, double left) {
    double b = angle_of(g, left, ahead);
    return b == -PI ? PI : b;
}

/* Eq. 43: gradient of the attractive potential for an attractor at offset (dx, dy). */
static struct grad attractive_gradient(double dx, double dy, double alpha, double k1, double k2) {
    double rho2 = dx * dx + dy * dy;
    if (rho2 < ATTRACTOR_SINGULAR_SQ) return (struct grad){-k1 * dx, -k1 * dy, 0.0};
    double a = k2 * alpha / rho2;
    return (struct grad){-k1 * dx + a * dy, -k1 * dy - a * dx, -k2 * alpha};
}

/* Eq. 45 (second row corrected): gradient of the repulsive potential of a neighbour. */
static struct grad repulsive_gradient(const struct report* g, double dx, double dy, double r, double beta) {
    if (!(r < g->rb + g->r0) || r < COINCIDENT) return (struct grad){0.0, 0.0, 0.0};
    double rhat = r - g->rb;
    double inv_rhat = 1.0 / (g->rhat_min > rhat ? g->rhat_min : rhat);
    double inv_r = 1.0 / r;
    double radial = g->k3 * (inv_rhat - 1.0 / g->r0) * inv_rhat * inv_rhat * inv_r;
    double tangential = g->k4 * beta * inv_r * inv_r;
    return (struct grad){radial * dx + tangential * dy, radial * dy - tangential * dx, -g->k4 * beta};
}

static void add(struct grad* a, struct grad b) {
    a->x += b.x;
    a->y += b.y;
    a->z += b.z;
}

/* Fig. 9: the gradient of the MRV's potential; returns what the MRV is doing. `follow[i]`
 * says whether neighbour i's beacon (or least hop count) draws it. */
static int potential_gradient(const struct report* g, double x, double y, double th, int sees,
                              const struct mrv_sensor_sample* s, uint32_t n, const uint8_t* follow,
                              struct grad* out) {
    struct grad sum = {0.0, 0.0, 0.0};
    int mode, any = 0;
    for (uint32_t i = 0; i < n; i++) any |= follow[i] != 0;
    if (sees) {
        if (g->stop_radius > 0.0 && hypot(x, y) < g->stop_radius) {
            mode = MRV_MODE_STOPPED;
        } else {
            double dx = 0.0 - x, dy = 0.0 - y;
            double alpha = wrap_angle(angle_of(g, dy, dx) - th);
            add(&sum, attractive_gradient(dx, dy, alpha, g->k1, g->k2));
            mode = MRV_MODE_SEES_TARGET;
        }
    } else if (g->cooperation && any) {
        double sn = sin(th), c = cos(th);
        uint32_t nearest = n;
        for (uint32_t i = 0; i < n; i++) {
            if (!follow[i]) continue;
            if (g->nearest) {
                if (nearest == n || s->neighbours[i].range < s->neighbours[nearest].range) nearest = i;
                continue;
            }
            double ahead = s->neighbours[i].ahead, left = s->neighbours[i].left;
            double dx = c * ahead - sn * left, dy = sn * ahead + c * left;
            add(&sum, attractive_gradient(dx, dy, bearing(g, ahead, left), g->k1, g->k2));
        }
        if (g->nearest) {
            double ahead = s->neighbours[nearest].ahead, left = s->neighbours[nearest].left;
            double dx = c * ahead - sn * left, dy = sn * ahead + c * left;
            add(&sum, attractive_gradient(dx, dy, bearing(g, ahead, left), g->k1, g->k2));
        }
        mode = MRV_MODE_FOLLOWS_BEACON;
    } else {
        *out = sum;
        return MRV_MODE_BLIND;
    }
    if (g->repulsion) {
        double reach = g->rb + g->r0, sn = sin(th), c = cos(th);
        for (uint32_t i = 0; i < n; i++) {
            double r = s->neighbours[i].range;
            if (!(r < reach)) continue;
            double ahead = s->neighbours[i].ahead, left = s->neighbours[i].left;
            double dx = c * ahead - sn * left, dy = sn * ahead + c * left;
            double beta = wrap_angle(bearing(g, ahead, left) - PI);
            add(&sum, repulsive_gradient(g, dx, dy, r, beta));
        }
    }
    *out = sum;
    return mode;
}

/* Eqs. 37 and 40: track rates down the gradient, closed form. */
static void track_rates(const struct report* g, double theta, struct grad d, double w[2]) {
    double norm = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    w[0] = w[1] = 0.0;
    if (!(norm >= GRADIENT_SINGULAR) || !isfinite(norm) || !isfinite(theta)) return;
    double s = sin(theta), c = cos(theta);
    double along = c * d.x + s * d.y;
    double turn = 0.5 * g->track_base * d.z;
    double scale = -g->gamma / norm;
    w[0] = scale * (along + turn) / g->radius_right;
    w[1] = scale * (along - turn) / g->radius_left;
}

/* agents/src/relay.rs: a heard beacon is hop 0, else a message's first byte; a blind MRV follows
 * the least hop count heard and sends it plus one, a seeing MRV sends 0. Returns the message's
 * length (0: none) and sets `follow` to the neighbours to follow. */
static uint32_t relay_view(int sees, const struct mrv_sensor_sample* s, const struct mrv_inbox* inbox, uint32_t n,
                           uint8_t* follow, uint8_t* message) {
    int hops[MRV_MAX_NEIGHBOURS], least = -1;
    for (uint32_t i = 0; i < n; i++) {
        int heard = inbox && i < inbox->n_messages && inbox->messages[i].len > 0;
        hops[i] = s->neighbours[i].beacon ? 0 : heard ? inbox->messages[i].bytes[0] : -1;
        if (hops[i] >= 0 && (least < 0 || hops[i] < least)) least = hops[i];
    }
    if (sees) {
        message[0] = 0;
        return 1;
    }
    if (least < 0) return 0;
    for (uint32_t i = 0; i < n; i++) follow[i] = hops[i] == least;
    message[0] = (uint8_t)(least + 1 < MAX_HOPS ? least + 1 : MAX_HOPS);
    return 1;
}

static int is(const struct mrv_controller_spec* spec, const char* key, const char* value) {
    return strcmp(mrv_param_text(spec, key, ""), value) == 0;
}

void* mrv_controller_new(const struct mrv_controller_spec* spec, char* why, size_t why_len) {
    if (!is(spec, "measurement", "truth")) {
        snprintf(why, why_len, "examples/c/report_controller.c runs truth mode only; the scenario's measurement is `%s`",
                 mrv_param_text(spec, "measurement", "?"));
        return NULL;
    }
    if (!is(spec, "control.search", "none") || !is(spec, "control.safety", "none")) {
        snprintf(why, why_len, "examples/c/report_controller.c is the report's law: control.search and control.safety must be `none`");
        return NULL;
    }
    struct report* g = calloc(1, sizeof *g);
    if (!g) return NULL;
    double n = NAN;
#define NUMBER(key) mrv_param_number(spec, key, n)
    g->k1 = NUMBER("control.k1"), g->k2 = NUMBER("control.k2"), g->k3 = NUMBER("control.k3");
    g->k4 = NUMBER("control.k4"), g->r0 = NUMBER("control.r0"), g->rhat_min = NUMBER("control.rhat_min");
    g->gamma = NUMBER("control.gamma"), g->stop_radius = NUMBER("control.stop_radius");
    g->track_base = NUMBER("vehicle.track_base");
    g->radius_right = NUMBER("vehicle.track_radius_right"), g->radius_left = NUMBER("vehicle.track_radius_left");
    /* control.repulsion_model = "contact" measures r̂ from surface to surface (r − 2·r_b). */
    g->rb = NUMBER("vehicle.body_radius") * (is(spec, "control.repulsion_model", "contact") ? 2.0 : 1.0);
    g->rates[0] = NUMBER("control.prescribed_rates[0]"), g->rates[1] = NUMBER("control.prescribed_rates[1]");
    g->slope[0] = NUMBER("control.prescribed_slope[0]"), g->slope[1] = NUMBER("control.prescribed_slope[1]");
#undef NUMBER
    g->relay = is(spec, "control.cooperation", "relay");
    g->cooperation = g->relay || is(spec, "control.cooperation", "true");
    g->nearest = is(spec, "control.beacon_rule", "nearest");
    g->repulsion = is(spec, "control.repulsion", "true");
    g->prescribed = is(spec, "control.law", "prescribed");
    g->libm_atan2 = is(spec, "control.atan2", "libm");
    return g;
}

int32_t mrv_controller_step(void* controller, const struct mrv_sensor_sample* s, const struct mrv_inbox* inbox,
                            struct mrv_reply* reply) {
    const struct report* g = controller;
    if (!(s->flags & MRV_SENSOR_TRUTH)) return 0; /* no pose to act on: stand still */
    double x = s->truth[0], y = s->truth[1], th = s->truth[2];
    int sees = (s->flags & MRV_SENSOR_TARGET_IN_RANGE) != 0;
    int mode;
    if (g->prescribed) {
        reply->track_rates[0] = g->rates[0] + g->slope[0] * s->time;
        reply->track_rates[1] = g->rates[1] + g->slope[1] * s->time;
        mode = MRV_MODE_PRESCRIBED;
    } else {
        uint32_t n = s->n_neighbours < MRV_MAX_NEIGHBOURS ? s->n_neighbours : MRV_MAX_NEIGHBOURS;
        uint8_t follow[MRV_MAX_NEIGHBOURS];
        for (uint32_t i = 0; i < n; i++) follow[i] = s->neighbours[i].beacon;
        if (g->relay) reply->message_len = relay_view(sees, s, inbox, n, follow, reply->message);
        struct grad d;
        mode = potential_gradient(g, x, y, th, sees, s, n, follow, &d);
        if (mode != MRV_MODE_BLIND) track_rates(g, th, d, reply->track_rates);
    }
    reply->beacon = (uint8_t)sees;
    reply->mode = (uint8_t)mode;
    reply->estimate[0] = x, reply->estimate[1] = y, reply->estimate[2] = th;
    return 0;
}

void mrv_controller_free(void* controller) { free(controller); }
