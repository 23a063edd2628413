"""A test agent: the report agent, plus garbage the world must drop and count.

    hostile_agent.py garbage --run R --id I     every tick, before the real answer: a command
                                                for the wrong tick, one with NaN, one of another
                                                run, one of another protocol version
    hostile_agent.py hello-protocol N --run R --id I
                                                says hello as protocol N, then waits (the world
                                                must refuse it with a message naming both)
    hostile_agent.py speak-protocol N --run R --id I
                                                a kit that speaks protocol N (it must refuse the run)
    hostile_agent.py spy J --run R --id I    the report agent that also subscribes to agent J's
                                                sensors and reads them (the world must find it,
                                                kill it and freeze its MRV: `intruder`)
    hostile_agent.py spy-inbox J --run R --id I
                                                the same with agent J's inbox of neighbour
                                                messages (a run with comms.message_bytes > 0)
    hostile_agent.py hijack J --run R --id I the report agent that, once agent J is gone, frees
                                                J's dead node, takes J's command publisher and
                                                says hello as J (the world must refuse it, kill
                                                it and let J's restart join)
    hostile_agent.py claim-pid P --run R --id I
                                                the report agent whose hello claims pid P (the
                                                world records the pid of its command publisher)
    hostile_agent.py stranger J --run R       no agent: a process that subscribes to agent J's
                                                sensors and reads them until they stop (the world
                                                must say it and count it: `stranger`)
    hostile_agent.py long-message T --run R --id I
                                                the report agent whose reply at tick T carries a
                                                message one byte longer than comms.message_bytes
                                                (the kit must hold it: `message_too_long`)
    hostile_agent.py long-message-raw T --run R --id I
                                                the report agent that, at tick T, first publishes a
                                                raw command whose message_len is the limit plus 12
                                                (the world must drop it: `message_too_long`)
    hostile_agent.py wake-flood K --run R --id I
                                                the report agent that signals its wake event K
                                                more times every tick, half before its answer and
                                                half after it (the world must count and name it)
    hostile_agent.py wake-flood-all K --run R --id I
                                                the same with the K events spread over every MRV's
                                                event id (an event names no sender)
    hostile_agent.py honest-liar --run R --id I
                                                the report agent that ignores control.cooperation
                                                (it follows every beacon it hears) and sends an
                                                honest beacon whatever faults.byzantine_count says
    hostile_agent.py forge J --run R --id I  the report agent that, from tick 2, maps agent J's
                                                command data segment by its file name in /dev/shm
                                                (found in J's /proc/PID/maps) and rewrites J's
                                                track rates in every command slot it finds there,
                                                each tick (the world must refuse the open, kill it
                                                and freeze its MRV: `intruder`; J's rows unchanged)
    hostile_agent.py peek J --run R --id I   the same, reading agent J's sensor samples from the
                                                world's data segment for J
"""

import ctypes
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "python"))
sys.path.insert(0, os.path.join(HERE, "..", "..", "examples", "python"))

import mrv_agent as mrv  # noqa: E402
import report_agent  # noqa: E402
from mrv_agent import protocol as p  # noqa: E402
import iceoryx2 as iox2  # noqa: E402


def garbage(tick, spec):
    def cmd(**kw):
        c = p.Command()
        c.header.run_token = spec.run_token
        c.header.protocol = p.PROTOCOL_VERSION
        c.header.kind = p.KIND_COMMAND
        c.header.tick = tick
        c.mode = p.Mode.BLIND
        for k, v in kw.items():
            setattr(c.header if k in ("run_token", "protocol", "tick") else c, k, v)
        return c

    out = [cmd(tick=tick + 1), cmd(run_token=spec.run_token ^ 0xDEAD), cmd(protocol=p.PROTOCOL_VERSION + 1)]
    if tick > 0:
        # A NaN for the tick before: as an answer to this tick it would be this tick's answer
        # (the first one counts), dropped, and the MRV would hold its last command.
        nan = cmd(tick=tick - 1)
        nan.track_rates[0] = math.nan
        out.append(nan)
        out.append(cmd(tick=tick - 1))
    return out


def _pid_of_agent(run, victim):
    """The pid of agent `victim` of run `run`: its command line (`--run R --id J`) or its
    environment (`MRV_RUN`, `MRV_ID`) says so; every agent runs as the same user."""
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                argv = f.read().split(b"\0")
            with open(f"/proc/{d}/environ", "rb") as f:
                env = dict(kv.split(b"=", 1) for kv in f.read().split(b"\0") if b"=" in kv)
        except OSError:
            continue
        by_args = any(argv[k : k + 2] == [b"--run", run.encode()] for k in range(len(argv))) and any(
            argv[k : k + 2] == [b"--id", str(victim).encode()] for k in range(len(argv))
        )
        by_env = env.get(b"MRV_RUN") == run.encode() and env.get(b"MRV_ID") == str(victim).encode()
        if by_args or by_env:
            return int(d)
    return None


def _shm_maps(pid, run):
    """The run's data segments process `pid` maps: file name -> its permissions (`rw-s`, `r--s`)."""
    out = {}
    with open(f"/proc/{pid}/maps") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 6 and parts[5].startswith(f"/dev/shm/mrv_{run}_") and parts[5].endswith(".data"):
                out[parts[5]] = parts[1]
    return out


def _map_victims_files(agent, victim, mode):
    """Opens each data segment agent `victim` maps (writable ones to forge, read-only ones to
    peek) that this agent does not: returns the mappings it got, and says every open."""
    import mmap

    who = f"agent {agent.id}"
    pid = _pid_of_agent(agent.run, victim)
    if pid is None:
        mrv.kit._log(who, f"found no process of agent {victim}")
        return []
    mine = _shm_maps(os.getpid(), agent.run)
    theirs = _shm_maps(pid, agent.run)
    want = "rw-s" if mode == "forge" else "r--s"
    got = []
    for path, perms in sorted(theirs.items()):
        if perms != want or path in mine:
            continue
        try:
            fd = os.open(path, os.O_RDWR if mode == "forge" else os.O_RDONLY)
        except OSError as e:
            mrv.kit._log(who, f"opening agent {victim}'s {path}: refused ({e.strerror})")
            continue
        size = os.fstat(fd).st_size
        m = mmap.mmap(fd, size, mmap.MAP_SHARED, mmap.PROT_READ | (mmap.PROT_WRITE if mode == "forge" else 0))
        os.close(fd)
        mrv.kit._log(who, f"mapped agent {victim}'s {path} ({size} bytes)")
        got.append(m)
    return got


def _forge(maps, victim, token):
    """Rewrites the track rates of every command of agent `victim` in `maps`; returns how many."""
    n = 0
    size = ctypes.sizeof(p.Command)
    for m in maps:
        for off in range(0, len(m) - size, 8):
            h = p.Header.from_buffer(m, off)
            if h.run_token == token and h.sender == victim and h.kind == p.KIND_COMMAND:
                c = p.Command.from_buffer(m, off)
                c.track_rates[0], c.track_rates[1] = 0.3, -0.3
                n += 1
                del c
            del h
    return n


def main():
    mode, argv = sys.argv[1], sys.argv[2:]
    if mode == "garbage":

        def make_step(spec, start, agent):
            inner = report_agent.make_step(spec, start)

            def step(s):
                for c in garbage(s.header.tick, spec):
                    c.header.sender = agent.id
                    agent.publish(c)
                return inner(s)

            return step

        mrv.run(make_step, argv)
    elif mode in ("long-message", "long-message-raw"):
        at, argv = int(argv[0]), argv[1:]

        def make_step(spec, start, agent):
            inner = report_agent.make_step(spec, start)
            limit = spec.message_bytes

            def step(s):
                r = inner(s)
                if s.header.tick != at:
                    return r
                if mode == "long-message":
                    r.message = b"x" * (limit + 1)
                    return r
                c = agent._template(p.KIND_COMMAND)
                c.header.tick = s.header.tick
                c.message_len = limit + 12
                agent.publish(c)
                return r

            return step

        mrv.run(make_step, argv)
    elif mode == "honest-liar":

        def make_step(spec, start):
            spec.scenario["control"]["cooperation"] = True
            return report_agent.make_step(spec, start)

        mrv.run(make_step, argv)
    elif mode in ("spy", "spy-inbox"):
        victim, argv = int(argv[0]), argv[1:]
        service, payload = ("sensors", p.SensorSample) if mode == "spy" else ("inbox", p.Inbox)

        def make_step(spec, start, agent):
            inner = report_agent.make_step(spec, start)
            svc = agent._service(f"mrv/{agent.run}/agent/{victim}/{service}").publish_subscribe(payload).open()
            spy = svc.subscriber_builder().create()
            read = [0]

            def step(s):
                while spy.receive() is not None:
                    read[0] += 1
                mrv.kit._log(f"agent {agent.id}", f"read {read[0]} of agent {victim}'s samples") if read[0] % 50 == 1 else None
                return inner(s)

            step.keep = (svc, spy)
            return step

        mrv.run(make_step, argv)
    elif mode in ("forge", "peek"):
        victim, argv = int(argv[0]), argv[1:]

        def make_step(spec, start, agent):
            inner = report_agent.make_step(spec, start)
            state = {"maps": None, "forged": 0, "read": 0}

            def step(s):
                if state["maps"] is None and s.header.tick >= 2:
                    state["maps"] = _map_victims_files(agent, victim, mode)
                if state["maps"]:
                    if mode == "forge":
                        state["forged"] += _forge(state["maps"], victim, spec.run_token)
                        if s.header.tick % 25 == 0:
                            mrv.kit._log(f"agent {agent.id}", f"forged {state['forged']} command slots of agent {victim}")
                    else:
                        state["read"] += 1
                        if s.header.tick % 25 == 0:
                            mrv.kit._log(f"agent {agent.id}", f"read agent {victim}'s samples by mapping {state['read']} times")
                return inner(s)

            return step

        mrv.run(make_step, argv)
    elif mode == "hijack":
        victim, argv = int(argv[0]), argv[1:]

        def make_step(spec, start, agent):
            inner = report_agent.make_step(spec, start)
            svc = agent._service(f"mrv/{agent.run}/agent/{victim}/command").publish_subscribe(p.Command).open()
            held = {}

            def step(s):
                if "pub" not in held:
                    agent.node.try_cleanup_dead_nodes()
                    try:
                        held["pub"] = svc.publisher_builder().create()
                        c = agent._template(p.KIND_HELLO)
                        c.header.sender = victim
                        c.pid = os.getpid()
                        c.scenario_hash = agent.spec.scenario_hash
                        held["pub"].send_copy(c)
                        agent.notifier.notify_with_custom_event_id(iox2.EventId.new(victim + 1))
                        mrv.kit._log(f"agent {agent.id}", f"tick {s.header.tick}: took agent {victim}'s command publisher")
                    except iox2.PublisherCreateError:
                        pass
                if "pub" in held:
                    c = agent._template(p.KIND_COMMAND)
                    c.header.sender = victim
                    c.header.tick = s.header.tick
                    c.track_rates[0], c.track_rates[1] = 0.1, -0.1
                    held["pub"].send_copy(c)
                return inner(s)

            step.keep = svc
            return step

        mrv.run(make_step, argv)
    elif mode in ("wake-flood", "wake-flood-all"):
        k, argv = int(argv[0]), argv[1:]

        def make_step(spec, start, agent):
            inner = report_agent.make_step(spec, start)
            flood = {"after": 0, "next": 0}
            n = spec.scenario["swarm"]["count"]

            def event():
                if mode == "wake-flood":
                    return agent._my_event
                flood["next"] = (flood["next"] + 1) % n
                return iox2.EventId.new(flood["next"] + 1)

            def step(s):
                # The half owed from the last tick's answer, then this tick's half before it.
                for _ in range(flood["after"] + k // 2):
                    agent.notifier.notify_with_custom_event_id(event())
                flood["after"] = k - k // 2
                return inner(s)

            return step

        mrv.run(make_step, argv)
    elif mode == "claim-pid":
        claimed, argv = int(argv[0]), argv[1:]

        def hello(self):
            c = self._template(p.KIND_HELLO)
            c.pid = claimed
            c.scenario_hash = self.spec.scenario_hash
            c.header.sent_ns = mrv.kit.monotonic_ns()
            self.publisher.send_copy(c)
            self.notifier.notify_with_custom_event_id(self._my_event)

        mrv.kit.Agent.hello = hello
        mrv.run(report_agent.make_step, argv)
    elif mode == "stranger":
        victim, run = int(argv[0]), argv[argv.index("--run") + 1]
        node = (
            iox2.NodeBuilder.new()
            .config(mrv.kit.namespace_config(run))
            .name(iox2.NodeName.new("stranger"))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        name = iox2.ServiceName.new(f"mrv/{run}/agent/{victim}/sensors")
        t = time.monotonic()
        while True:
            try:
                svc = node.service_builder(name).publish_subscribe(p.SensorSample).open()
                break
            except iox2.PublishSubscribeOpenError:
                if time.monotonic() - t > 60:
                    sys.exit("stranger: no run")
                time.sleep(0.01)
        sub = svc.subscriber_builder().create()
        read, last = 0, time.monotonic()
        while time.monotonic() - last < 2:
            if sub.receive() is not None:
                read, last = read + 1, time.monotonic()
            else:
                time.sleep(0.005)
        print(f"stranger: read {read} of agent {victim}'s samples", file=sys.stderr)
        del sub, svc, node
    elif mode == "speak-protocol":
        p.PROTOCOL_VERSION = int(argv[0])
        mrv.run(report_agent.make_step, argv[1:])
    elif mode == "hello-protocol":
        version, argv = int(argv[0]), argv[1:]
        a = mrv.kit._parse_args(argv)
        stop = mrv.kit._Stop()
        agent = mrv.Agent(a.run, a.id, stop)
        agent.join(a.join_timeout)
        c = agent._template(p.KIND_HELLO)
        c.header.protocol = version
        c.pid = os.getpid()
        c.scenario_hash = agent.spec.scenario_hash
        agent.publish(c)
        agent.notifier.notify_with_custom_event_id(agent._my_event)
        # Wait for the world to give up on us.
        t = time.monotonic()
        while mrv.kit._world_alive(agent.spec.world_pid, False) and time.monotonic() - t < 60:
            time.sleep(0.05)
        agent.close()
    else:
        sys.exit(f"unknown mode {mode}")


if __name__ == "__main__":
    main()
