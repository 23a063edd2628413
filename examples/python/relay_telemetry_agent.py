"""The report's relay agent with its own state in the results: values and a mode of its own.

It is ``report_agent.py`` (the report's law, ``control.cooperation = "relay"``: a blind MRV
follows the neighbours that heard the target over the fewest hops) with a declaration
(docs/your-agent.md, "Values and modes of your own"): every tick it reports

- ``hops``: the hop count it sent (0: it sees the target; none while nothing was heard),
- ``following``: how many neighbours it follows,
- ``nearest`` [m]: the range to its nearest neighbour,

and a blind MRV that follows a relayed hop count (no neighbour of it sees the target) says so
with its own mode ``follows_relay`` instead of the report's ``follows_beacon``:

    swarm run relay --variant relay --agent-command 'python3 examples/python/relay_telemetry_agent.py'
    swarm export runs/relay/relay --telemetry         # telemetry.csv: tick,time,id,hops,following,nearest

The values and the mode are in ``run.bin`` and ``summary.json``'s ``telemetry``; the MRVs move
exactly as with ``report_agent.py``.
"""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import report_agent  # noqa: E402

mrv = report_agent.mrv

VALUES = [("hops", ""), ("following", ""), ("nearest", "m")]
MODES = ["follows_relay"]


def make_step(spec, start):
    inner = report_agent.make_step(spec, start)

    def step(s):
        r = inner(s)
        hops = r.message[0] if r.message else math.nan
        seen = mrv.neighbours(s)
        ranges = [n[0] for n in seen]
        following = math.nan
        if r.mode == mrv.Mode.FOLLOWS_BEACON:
            # Whom the relay followed: the neighbours with the least hop count heard.
            sees = s.has(mrv.TARGET_IN_RANGE)
            _, followed = report_agent.relay_view(sees, [n[4] for n in seen], s.messages_by_neighbour())
            following = sum(followed)
            if hops > 1:
                # No neighbour sees the target: it follows a relayed estimate.
                r.mode = "follows_relay"
        r.telemetry = {"hops": hops, "following": following, "nearest": min(ranges) if ranges else math.nan}
        return r

    return mrv.declare(step, values=VALUES, modes=MODES)


if __name__ == "__main__":
    mrv.run(make_step)
