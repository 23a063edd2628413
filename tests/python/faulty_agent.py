"""A newcomer's agent with one mistake, for the tests of what the world and the kit do with it.

It steers like examples/python/minimal_agent.py (truth mode), and from tick K on makes the
mistake named by ``--fault KIND@K``:

    nan@K       track_rates[0] = NaN on tick K only
    rate@K      track_rates[0] = 1e4 on tick K only
    mode@K      mode = 9 on tick K only
    type@K      track_rates = "fast" on tick K only
    raise@K     the step raises on tick K only
    raise-from@K  the step raises on every tick from K on
    nan-from@K  NaN on every tick from K on
    slow:MS@K   the step takes MS milliseconds on every tick from K on
    pause:MS@K  the step takes MS milliseconds on tick K only
    clock@K     track_rates[0] gets the wall clock's microseconds (a millionth of a rad/s
                each) on every tick from K on: not a function of its samples, so a replay differs
    exit@K      the process exits with status 7 at tick K (a crash the kit cannot catch)
    leak@K      from the second run this process serves on (a module-level counter: state
                that outlives a run), track_rates[0] += 1e-3 on every tick from K on
    hang-next@K told a next run follows (warm agents), it never reads the spec nor says hello
    zero-clock@K every header's send and receive time is 0 (what docs/protocol.md allows: "0
                in-process"), from the first message on

``--mrv I`` makes the mistake on MRV I only, ``--seeds S,T`` only in the runs of those seeds;
``--tag WORD`` does nothing (a test finds its own processes by it).

``--unchecked`` sends the reply without the kit's check (as an agent in another language
would), so that the world's validation meets the mistake; ``--on-error raise`` ends the agent
at the first error instead of holding.
"""

import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))

import mrv_agent as mrv  # noqa: E402
import mrv_agent.kit as kit  # noqa: E402


def parse(argv):
    global ONLY_MRV, ONLY_SEEDS
    fault, unchecked, on_error, rest = None, False, "hold", []
    it = iter(argv)
    for a in it:
        if a == "--fault":
            fault = next(it)
        elif a == "--mrv":
            ONLY_MRV = int(next(it))
        elif a == "--seeds":
            ONLY_SEEDS = {int(x) for x in next(it).split(",")}
        elif a == "--tag":
            next(it)
        elif a == "--unchecked":
            unchecked = True
        elif a == "--on-error":
            on_error = next(it)
        else:
            rest.append(a)
    kind, _, at = fault.partition("@")
    return kind, int(at), unchecked, on_error, rest


ONLY_MRV, ONLY_SEEDS = None, None
if "zero-clock" in " ".join(sys.argv):
    kit.monotonic_ns = lambda: 0
if "hang-next" in " ".join(sys.argv):
    # Told of the next run, this agent hangs (as a buggy agent would) instead of joining it.
    kit.Agent.next_spec = lambda self, timeout: time.sleep(1e6)
#: Runs this process has served (module state that outlives a run: what `leak` misuses).
RUNS = 0
kind, at, unchecked, on_error, rest = parse(sys.argv[1:])
if unchecked:
    kit.check_reply = lambda r, *limits: None


def make_step(spec, start):
    global RUNS
    RUNS += 1
    gamma = spec.scenario["control"]["gamma"]
    v = spec.scenario["vehicle"]
    faulty = (ONLY_MRV is None or start.id == ONLY_MRV) and (ONLY_SEEDS is None or spec.scenario["seed"] in ONLY_SEEDS)
    leaked = RUNS > 1

    def step(s):
        x, y, th = s.truth
        err = math.remainder(math.atan2(-y, -x) - th, math.tau)
        turn = 0.5 * err
        w = [
            (gamma + 0.5 * v["track_base"] * turn) / v["track_radius_right"],
            (gamma - 0.5 * v["track_base"] * turn) / v["track_radius_left"],
        ]
        tick = s.header.tick
        mode = mrv.Mode.SEES_TARGET
        if not faulty:
            return mrv.Reply(track_rates=w, beacon=True, mode=mode, estimate=(x, y, th))
        once = tick == at
        if kind == "nan" and once or kind == "nan-from" and tick >= at:
            w[0] = float("nan")
        elif kind == "rate" and once:
            w[0] = 1e4
        elif kind == "mode" and once:
            mode = 9
        elif kind == "type" and once:
            w = "fast"
        elif kind == "raise" and once or kind == "raise-from" and tick >= at:
            raise RuntimeError("a bug in my controller")
        elif kind.startswith("slow:") and tick >= at:
            time.sleep(int(kind[5:]) / 1000)
        elif kind == "clock" and tick >= at:
            w[0] += (time.time_ns() // 1000 % 1000) * 1e-6
        elif kind.startswith("pause:") and once:
            time.sleep(int(kind[6:]) / 1000)
        elif kind == "exit" and once:
            os._exit(7)
        elif kind == "leak" and leaked and tick >= at:
            w[0] += 1e-3
        return mrv.Reply(track_rates=w, beacon=True, mode=mode, estimate=(x, y, th))

    return step


mrv.run(make_step, rest, on_error=on_error)
