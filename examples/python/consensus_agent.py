"""Average consensus over messages between neighbours (``comms``), in Python.

What the swarm agrees on: the mean distance to the target of the MRVs it can reach. Each MRV
starts from its own true distance (from the spec) and, every tick, sends its current value and
how many messages it heard the tick before (12 bytes: a little-endian float64 and a uint32),
then moves its value toward what its neighbours sent, with Metropolis weights:

    x_i <- x_i + sum_j (x_j - x_i) / (1 + max(d_i, d_j))     over the messages delivered

where d is the count each MRV sent. The weights are the same seen from both ends, and messages
reach both ways (range is symmetric), so the sum over every group of MRVs that can hear each
other is kept and each group's values converge to that group's mean, without anyone knowing
the group. The MRVs stand still: the graph stays fixed.

    swarm run fig10 --variant cooperation --set comms.message_bytes=12 \\
        --agent-command 'python3 examples/python/consensus_agent.py'

A message that is lost (``comms.loss``), late (``comms.delay_ticks``) or a liar's
(``faults.byzantine_lie = "garbage"``) breaks the symmetry: try them and watch the values
drift; what each MRV sent is in ``run.bin`` (``swarm view`` shows it under the pointer).
"""

import math
import os
import struct
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))

import mrv_agent as mrv  # noqa: E402

VALUE = struct.Struct("<dI")


def make_step(spec, start):
    if spec.message_bytes < VALUE.size:
        raise mrv.Refused(
            f"examples/python/consensus_agent.py sends 12-byte messages; the run's comms.message_bytes is "
            f"{spec.message_bytes} (set comms.message_bytes=12)"
        )
    x0, y0, _ = start.pose
    # The value, and the count of messages this MRV sent with it the tick before.
    state = {"x": math.hypot(x0, y0), "d": 0}

    def step(s):
        x, d = state["x"], state["d"]
        heard = [VALUE.unpack(m) for _, m in s.messages() if len(m) == VALUE.size]
        if d > 0:  # the first tick's counts are 0 for everybody: no weights yet
            state["x"] = x + sum((xj - x) / (1 + max(d, dj)) for xj, dj in heard if math.isfinite(xj))
        state["d"] = len(heard)
        message = VALUE.pack(state["x"], state["d"])
        return mrv.Reply(mode=mrv.Mode.STOPPED, estimate=start.pose, message=message)

    return step


if __name__ == "__main__":
    mrv.run(make_step)
