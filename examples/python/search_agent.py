"""A small search controller, to show the kit's API: a blind MRV drives an outward spiral
around where it started until its target detector fires, then heads for the target.

    swarm run fig10 --variant no_cooperation --agent-command 'python3 examples/python/search_agent.py'

Truth mode (the controller uses the true pose). Forward speed and turn rate map to track
rates through the two-track kinematics (Eq. 1): v = R(w_r + w_l)/2, turn = R(w_r - w_l)/R_w.
"""

import math
import os
import sys

try:
    import mrv_agent as mrv
except ImportError:  # a checkout without `pip install ./python`
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
    import mrv_agent as mrv

SPEED = 1.0  # m/s, forward
SPACING = 30.0  # m between spiral arms
HEADING_GAIN = 0.5  # 1/s, turn rate per radian of heading error toward the target


def wrap(a):
    return (a + math.pi) % math.tau - math.pi


def make_step(spec, start):
    sc = spec.scenario
    if sc["measurement"] != "truth":
        raise mrv.Refused("examples/python/search_agent.py runs truth mode only")
    v = sc["vehicle"]
    rr, rl, base = v["track_radius_right"], v["track_radius_left"], v["track_base"]
    arrival = sc["arrival"]["radius"]
    cx, cy = start.pose[0], start.pose[1]

    def rates(speed, turn):
        # Eq. 1 inverted: v = (rr w_r + rl w_l)/2, turn = (rr w_r - rl w_l)/base.
        return ((speed + 0.5 * base * turn) / rr, (speed - 0.5 * base * turn) / rl)

    def step(s):
        x, y, th = s.truth[0], s.truth[1], s.truth[2]
        sees = s.has(mrv.TARGET_IN_RANGE)
        if sees:
            if math.hypot(x, y) < 0.5 * arrival:
                w, mode = (0.0, 0.0), mrv.Mode.STOPPED
            else:
                err = wrap(math.atan2(-y, -x) - th)
                w, mode = rates(SPEED * max(0.0, math.cos(err)), HEADING_GAIN * err), mrv.Mode.SEES_TARGET
        else:
            # An Archimedean spiral r = SPACING * phi / 2pi: at radius r the turn rate that keeps
            # the arms SPACING apart is about v / r (never tighter than a 5 m circle).
            r = max(5.0, math.hypot(x - cx, y - cy))
            w, mode = rates(SPEED, SPEED / r * (1.0 - SPACING / (math.tau * r))), mrv.Mode.SEARCHING
        return mrv.Reply(track_rates=w, beacon=sees, mode=mode, estimate=(x, y, th))

    return step


if __name__ == "__main__":
    mrv.run(make_step)
