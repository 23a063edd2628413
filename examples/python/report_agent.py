"""The report's controller in Python: the potential-gradient law (Eqs. 37, 40), the attractive
and repulsive potentials (Eqs. 41-45) and the Fig. 9 can-see / can't-see rule, in truth mode.

It mirrors agents/src/{controller,cooperation,potential}.rs operation for operation (the same
IEEE additions and products in the same order, libm's sin, cos, sqrt and hypot, and the
bearings' atan2 of model/src/atan.rs, or libm's under `control.atan2 = "libm"`), so a run of
these agents writes the same bytes as `swarm sim`:

    swarm run fig10 --variant cooperation --agent-command 'python3 examples/python/report_agent.py'

The filter (Eqs. 11-26) is not here: in `truth` measurement mode the controller uses the true
pose, as the report's swarm figures do; another mode is refused with a message.
"""

import ctypes
import math
import os
import struct
import sys

try:
    import mrv_agent as mrv
except ImportError:  # a checkout without `pip install ./python`
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
    import mrv_agent as mrv

PI = math.pi
TAU = math.tau
# Rust's f64::hypot is libm's; Python's math.hypot is its own algorithm (it may differ in the
# last bit), so the one hypot of the law comes from libm.
_libm = ctypes.CDLL("libm.so.6")
_libm.hypot.restype = ctypes.c_double
_libm.hypot.argtypes = (ctypes.c_double, ctypes.c_double)
hypot = _libm.hypot

GRADIENT_SINGULAR = 1e-12  # controller.rs
ATTRACTOR_SINGULAR_SQ = 1e-12  # potential.rs
COINCIDENT = 1e-9  # potential.rs


def wrap_angle(a):
    """An angle in (-pi, pi] (model/src/angles.rs)."""
    if -PI < a <= PI:
        return a
    once = a - TAU if a > PI else a + TAU
    if -PI < once <= PI:
        return once
    if not math.isfinite(a):
        return a
    r = math.fmod(a, TAU)  # Rust's rem_euclid: fmod, then into [0, 2pi)
    if r < 0.0:
        r += TAU
    return r - TAU if r > PI else r


# model/src/atan.rs: the bounds of its three reductions and its series, operation for operation.
TAN_PI_16 = 0.198912367379658
TAN_3PI_16 = 0.6681786379192989
TAN_PI_8 = 0.41421356237309505
_SERIES = [1.0 / k for k in (19.0, 17.0, 15.0, 13.0, 11.0, 9.0, 7.0, 5.0, 3.0)]


def atan2_batched(y, x):
    """model::atan::atan2: the bearings' atan2 of the Rust agent (control.atan2 = "batched")."""
    ax, ay = abs(x), abs(y)
    swap = ay > ax
    num, den = (ax, ay) if swap else (ay, ax)
    t = 0.0 if den == 0.0 else num / den
    if t <= TAN_PI_16:
        c, atan_c = 0.0, 0.0
    elif t <= TAN_3PI_16:
        c, atan_c = TAN_PI_8, PI / 8.0
    else:
        c, atan_c = 1.0, PI / 4.0
    z = (t - c) / (1.0 + t * c)
    z2 = z * z
    p = -1.0 / 21.0
    for k, coef in enumerate(_SERIES):
        p = p * z2 + (coef if k % 2 == 0 else -coef)
    a = atan_c + (z - z * z2 * p)
    if swap:
        a = PI / 2.0 - a
    if math.copysign(1.0, x) < 0.0:
        a = PI - a
    return math.copysign(a, y)


atan2 = atan2_batched  # make_step sets it from control.atan2


def bearing(ahead, left):
    """Body-frame bearing of a neighbour in (-pi, pi]."""
    b = atan2(left, ahead)
    return PI if b == -PI else b


def attractive_gradient(dx, dy, alpha, k1, k2):
    """Eq. 43: gradient of the attractive potential for an attractor at offset (dx, dy)."""
    rho2 = dx * dx + dy * dy
    if rho2 < ATTRACTOR_SINGULAR_SQ:
        return (-k1 * dx, -k1 * dy, 0.0)
    a = k2 * alpha / rho2
    return (-k1 * dx + a * dy, -k1 * dy - a * dx, -k2 * alpha)


def repulsive_gradient(dx, dy, r, beta, rep):
    """Eq. 45 (second row corrected): gradient of the repulsive potential of a neighbour."""
    k3, k4, rb, r0, rhat_min = rep
    if not (r < rb + r0) or r < COINCIDENT:
        return (0.0, 0.0, 0.0)
    inv_rhat = 1.0 / max(r - rb, rhat_min)
    inv_r = 1.0 / r
    radial = k3 * (inv_rhat - 1.0 / r0) * inv_rhat * inv_rhat * inv_r
    tangential = k4 * beta * inv_r * inv_r
    return (radial * dx + tangential * dy, radial * dy - tangential * dx, -k4 * beta)


_AHEAD_LEFT = struct.Struct("<dd")


def potential_gradient(x, y, th, sees_target, ranges, beacons, offsets, g):
    """Fig. 9: the gradient of the MRV's potential and what the MRV is doing.

    The neighbours come as their ranges and beacons (lists, in the sample's order) and ``offsets(i)``,
    the body-frame ``(ahead, left)`` of neighbour ``i``: only the neighbours that enter the
    potential are decoded (a Python agent's time goes into exactly this loop)."""
    gx = gy = gz = 0.0
    sc = None
    k1, k2 = g.k1, g.k2
    if sees_target:
        if g.stop_radius > 0.0 and hypot(x, y) < g.stop_radius:
            mode = mrv.Mode.STOPPED
        else:
            dx, dy = 0.0 - x, 0.0 - y
            alpha = wrap_angle(atan2(dy, dx) - th)
            ax, ay, az = attractive_gradient(dx, dy, alpha, k1, k2)
            gx += ax
            gy += ay
            gz += az
            mode = mrv.Mode.SEES_TARGET
    elif g.cooperation and any(beacons):
        lit = [i for i, b in enumerate(beacons) if b != 0]
        if g.beacon_rule == "nearest":
            lit = [min(lit, key=ranges.__getitem__)]
        sc = (math.sin(th), math.cos(th))
        s, c = sc
        for i in lit:
            ahead, left = offsets(i)
            dx, dy = c * ahead - s * left, s * ahead + c * left
            ax, ay, az = attractive_gradient(dx, dy, bearing(ahead, left), k1, k2)
            gx += ax
            gy += ay
            gz += az
        mode = mrv.Mode.FOLLOWS_BEACON
    else:
        return (0.0, 0.0, 0.0), mrv.Mode.BLIND
    rep = g.repulsion
    if rep is not None:
        reach = rep[2] + rep[3]
        for i, r in enumerate(ranges):
            if not r < reach:
                continue
            if sc is None:
                sc = (math.sin(th), math.cos(th))
            s, c = sc
            ahead, left = offsets(i)
            dx, dy = c * ahead - s * left, s * ahead + c * left
            beta = wrap_angle(bearing(ahead, left) - PI)
            rx, ry, rz = repulsive_gradient(dx, dy, r, beta, rep)
            gx += rx
            gy += ry
            gz += rz
    return (gx, gy, gz), mode


def track_rates(theta, grad, gamma, v):
    """Eqs. 37 and 40: track rates down the gradient, closed form."""
    gx, gy, gz = grad
    norm = math.sqrt(gx * gx + gy * gy + gz * gz)
    if not (norm >= GRADIENT_SINGULAR) or not math.isfinite(norm) or not math.isfinite(theta):
        return (0.0, 0.0)
    s, c = math.sin(theta), math.cos(theta)
    along = c * gx + s * gy
    turn = 0.5 * v["track_base"] * gz
    scale = -gamma / norm
    return (scale * (along + turn) / v["track_radius_right"], scale * (along - turn) / v["track_radius_left"])


class Gains:
    """The constants of the law (cooperation.rs, ``Gains``)."""

    def __init__(self, c, v):
        self.k1, self.k2 = c["k1"], c["k2"]
        self.cooperation, self.beacon_rule, self.stop_radius = c["cooperation"], c["beacon_rule"], c["stop_radius"]
        # control.repulsion_model = "contact" measures r̂ from surface to surface (r − 2·r_b).
        rb = v["body_radius"] * (2.0 if c.get("repulsion_model", "report") == "contact" else 1.0)
        self.repulsion = (c["k3"], c["k4"], rb, c["r0"], c["rhat_min"]) if c["repulsion"] else None


MAX_HOPS = 254


def relay_view(sees, beacons, messages):
    """agents/src/relay.rs: the hop count to send and the neighbours to follow. A heard beacon
    is hop 0, else a message's first byte; a blind MRV follows the least hop count heard and
    sends it plus one, a seeing MRV sends 0."""
    hops = [0 if b else (m[0] if m else None) for b, (_, m) in zip(beacons, messages)]
    heard = [h for h in hops if h is not None]
    least = min(heard) if heard else None
    if sees:
        return b"\x00", beacons
    if least is None:
        return b"", beacons
    return bytes([min(least + 1, MAX_HOPS)]), [1 if h == least else 0 for h in hops]


def make_step(spec, start):
    sc = spec.scenario
    if sc["measurement"] != "truth":
        raise mrv.Refused(
            f"examples/python/report_agent.py runs truth mode only; the scenario's measurement is "
            f"`{sc['measurement']}` (its filter is agents/src/ekf.rs: use `swarm agent` for it)"
        )
    c, v = sc["control"], sc["vehicle"]
    if c.get("search", "none") != "none":
        raise mrv.Refused(
            f"examples/python/report_agent.py is the report's law, where a blind MRV stands still; the scenario's "
            f"control.search is `{c['search']}` (agents/src/search.rs: use `swarm agent` for it)"
        )
    if c.get("safety", "none") != "none":
        raise mrv.Refused(
            f"examples/python/report_agent.py has no safety filter; the scenario's control.safety is "
            f"`{c['safety']}` (agents/src/safety.rs: use `swarm agent` for it)"
        )
    g = Gains(c, v)
    relay = c["cooperation"] == "relay"
    global atan2
    atan2 = math.atan2 if c.get("atan2", "batched") == "libm" else atan2_batched
    gamma, law = c["gamma"], c["law"]
    (a0, a1), (b0, b1) = c["prescribed_rates"], c["prescribed_slope"]
    zeros = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    first, size = mrv.SensorSample.neighbours.offset, ctypes.sizeof(mrv.NeighbourObs)
    beacon_at = mrv.NeighbourObs.beacon.offset
    ahead_left = _AHEAD_LEFT.unpack_from
    # truth (3 doubles) then flags (u32), adjacent in SensorSample.
    truth_at = mrv.SensorSample.truth.offset
    assert mrv.SensorSample.flags.offset == truth_at + 24
    pose_flags = struct.Struct("<dddI").unpack_from

    def step(s):
        raw = memoryview(s).cast("B")
        x, y, th, flags = pose_flags(raw, truth_at)
        if not flags & mrv.TRUTH:
            return mrv.Reply()  # no pose to act on: stand still
        sees = flags & mrv.TARGET_IN_RANGE != 0
        if law == "prescribed":
            w, mode = (a0 + b0 * s.time, a1 + b1 * s.time), mrv.Mode.PRESCRIBED
        else:
            # The neighbour array read in place: ranges and beacons as strided views.
            n = min(s.n_neighbours, mrv.MAX_NEIGHBOURS)
            block = raw[first : first + size * n]
            ranges = block.cast("d")[:: size // 8].tolist()
            beacons = block[beacon_at::size].tolist()
            message = b""
            if relay:
                message, beacons = relay_view(sees, beacons, s.messages_by_neighbour())
            grad, mode = potential_gradient(
                x, y, th, sees, ranges, beacons, lambda i: ahead_left(block, size * i + 8), g
            )
            w = (0.0, 0.0) if mode == mrv.Mode.BLIND else track_rates(th, grad, gamma, v)
            if relay:
                return mrv.Reply(
                    track_rates=w, beacon=sees, mode=mode, estimate=(x, y, th), covariance=zeros, message=message
                )
        return mrv.Reply(track_rates=w, beacon=sees, mode=mode, estimate=(x, y, th), covariance=zeros)

    return step


if __name__ == "__main__":
    mrv.run(make_step)
