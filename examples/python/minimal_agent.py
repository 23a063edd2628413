"""The example of docs/your-agent.md, whole (the tests run it): head for the target when
it is in sensing range, stand still otherwise. Truth mode.

    swarm run fig10 --agent-command ".venv/bin/python examples/python/minimal_agent.py"

(in a venv with `pip install iceoryx2==0.10.0 ./python`: a bare `python3` has no iceoryx2;
docs/agents.md says more)
"""

import os
import sys

try:
    import mrv_agent  # noqa: F401
except ImportError:  # a checkout without `pip install ./python`
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))

import math
import mrv_agent as mrv                      # pip install iceoryx2==0.10.0 ./python

def make_step(spec, start):                  # once, after joining: the run's spec, this MRV's start
    gamma = spec.scenario["control"]["gamma"]  # the resolved scenario, as a dict
    v = spec.scenario["vehicle"]

    def step(s):                             # every tick: s is the SensorSample, read in place
        x, y, th = s.truth                   # truth mode; or s.odometry, s.fix_range, s.fix_heading…
        sees = s.has(mrv.TARGET_IN_RANGE)
        if not sees:                         # s.valid_neighbours(): range, ahead, left, beacon
            return mrv.Reply(mode=mrv.Mode.BLIND)
        err = math.remainder(math.atan2(-y, -x) - th, math.tau)
        turn, speed = 0.5 * err, gamma       # Eq. 1 inverted: track rates from speed and turn
        w = ((speed + 0.5 * v["track_base"] * turn) / v["track_radius_right"],
             (speed - 0.5 * v["track_base"] * turn) / v["track_radius_left"])
        return mrv.Reply(track_rates=w, beacon=True, mode=mrv.Mode.SEES_TARGET, estimate=(x, y, th))
    return step

mrv.run(make_step)                           # --run R --id I, or $MRV_RUN and $MRV_ID
