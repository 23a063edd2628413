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
"""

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
