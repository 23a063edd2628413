"""An MRV agent process in Python: join a run, say hello, answer every tick, exit cleanly.

The user writes one function, sample in, reply out (see ``run``). Everything else is the
protocol of ``docs/protocol.md``: the run's namespace, the JSON spec, the ports, the hello, the
run's wake policy, and the exits (Stop, the world's death, SIGTERM or SIGINT).

Samples are read in place from shared memory (a ctypes view of the loaned sample, valid only
during the call) and the reply is written straight into a loaned command: no message is copied.
"""

import ctypes
import gc
import json
import math
import os
import signal
import sys
import time

import iceoryx2 as iox2

from . import protocol as p
from .telemetry import Declaration

#: Environment of a program that ``swarm run --agent-command`` spawns.
RUN_ENV = "MRV_RUN"
ID_ENV = "MRV_ID"
#: Set instead (beside ``MRV_ID``, its first) for a process that hosts several MRVs: ``A..B``.
IDS_ENV = "MRV_IDS"
#: Set by the world when it asks the program to be its fork server (see ``_serve_forks``).
FORK_ENV = "MRV_FORK_SERVER"
#: The run spec the world gave this process's fork server (its forks need not read it), and
#: the run it is of.
_GIVEN_SPEC = None
_GIVEN_SPEC_RUN = None
#: Set by the world for every agent it spawns: its pid (the agent dies with it).
PARENT_ENV = "MRV_WORLD_PID"

#: ``Agent.loop``'s end when the world said Next: another run follows on the same ports.
NEXT = -1

#: Exit codes, the same as ``swarm agent``'s (``layout.Exit``, generated from ipc/src/exit.rs).
EXIT_STOPPED = p.Exit.DONE
#: ``on_error="raise"``: the step raised or returned a reply the world would drop.
EXIT_STEP_FAILED = p.Exit.FAILURE
EXIT_REFUSED = p.Exit.BAD_INPUT
EXIT_WORLD_GONE = p.Exit.AGENT_FAILED
#: The run ended (Stop), but on some ticks the step failed and the last valid reply was held.
EXIT_STEP_ERRORS = p.Exit.STEP_ERRORS
EXIT_SIGNALLED = p.Exit.TERMINATED
EXIT_INTERRUPTED = p.Exit.INTERRUPTED

#: ``Command.held`` for a ``ReplyError`` of each reason (any other error: ``STEP_ERROR``).
_HELD_REASONS = {
    "non_finite": p.Held.NON_FINITE,
    "absurd_track_rate": p.Held.ABSURD_TRACK_RATE,
    "bad_mode": p.Held.BAD_MODE,
    "wrong_type": p.Held.WRONG_TYPE,
    "message_too_long": p.Held.MESSAGE_TOO_LONG,
}

#: ``Reply.mode`` values an agent may send (5 frozen and 6 parked are the world's): the
#: generated layout's list, the one the world validates against.
AGENT_MODES = p.AGENT_MODES

_LIVENESS_EVERY_S = 0.1

# What the loop reads of a SensorSample, in one call: the header's run_token, protocol, tick
# and kind, and wake_after.
_SAMPLE_HEADER = p.struct_of(
    p.SensorSample, ["header.run_token", "header.protocol", "header.tick", "header.kind", "wake_after"]
)
# A whole Command, in one call (docs/protocol.md, "Command"): the fields up to scenario_hash,
# then n_hypotheses and everything after it zero (one Gaussian: the loaned memory is not
# zeroed, and `x` pads write zeros).
_COMMAND = p.struct_of(
    p.Command,
    ["header." + f for f in ("run_token", "protocol", "flags", "tick", "sender", "kind", "sent_ns")]
    + ["track_rates", "estimate", "covariance", "nis", "update_dim", "beacon", "mode", "held", "received_ns", "pid"]
    + ["message_len", "scenario_hash", "message", "n_values", "values"],
    whole=True,
)
_NO_VALUES = (0.0,) * p.MAX_VALUES
assert _COMMAND.size == ctypes.sizeof(p.Command) and _SAMPLE_HEADER.size == p.SensorSample.wake_after.offset + 4
_PR_SET_PDEATHSIG = 1
_PR_SET_NAME = 15


class Refused(Exception):
    """The run cannot be joined (another protocol, a bad id, a taken MRV): one line, exit 2."""


class ReplyError(ValueError):
    """A reply the world would drop, or could not even be sent: names the field, its value,
    the reason (the world's drop reason, ``docs/agents.md``), the MRV and the tick."""

    def __init__(self, field, value, reason, rule, mrv=None, tick=None):
        self.field, self.value, self.reason, self.rule = field, value, reason, rule
        self.mrv, self.tick = mrv, tick
        super().__init__(self._text())

    def _text(self):
        where = "" if self.mrv is None else f"MRV {self.mrv}, tick {self.tick}: "
        return f"{where}reply.{self.field} = {self.value!r}: {self.reason} ({self.rule})"

    def at(self, mrv, tick):
        """The same error, said of MRV ``mrv`` at tick ``tick``."""
        self.mrv, self.tick = mrv, tick
        self.args = (self._text(),)
        return self


def _numbers(r, field, n, max_abs=None):
    v = getattr(r, field)
    if isinstance(v, (str, bytes)):
        raise ReplyError(field, v, "wrong_type", f"a sequence of {n} numbers") from None
    try:
        items = tuple(v)
    except TypeError:
        raise ReplyError(field, v, "wrong_type", f"a sequence of {n} numbers") from None
    if len(items) != n:
        raise ReplyError(field, v, "wrong_type", f"a sequence of {n} numbers, not {len(items)}")
    for k, x in enumerate(items):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ReplyError(f"{field}[{k}]", x, "wrong_type", "a number (int or float)")
        if not math.isfinite(x):
            raise ReplyError(f"{field}[{k}]", x, "non_finite", "every number must be finite")
        if max_abs is not None and abs(x) > max_abs:
            raise ReplyError(
                f"{field}[{k}]", x, "absurd_track_rate", f"|track rate| must not exceed the run's max_track_rate {max_abs}"
            )


def check_reply(r, max_track_rate=math.inf, message_bytes=p.MAX_MESSAGE_BYTES, declaration=None) -> int:
    """Raises ``ReplyError`` for a reply the world would drop (``non_finite``,
    ``absurd_track_rate``, ``bad_mode``, ``message_too_long``) or that cannot be encoded
    (``wrong_type``); returns the reply's mode value (a mode of the agent's own may be given by
    its name in ``declaration``). ``telemetry`` is not checked here: a bad value never holds a
    reply (``Declaration.values_of``)."""
    if not isinstance(r, Reply):
        raise ReplyError("<step's return value>", r, "wrong_type", "step must return a mrv_agent.Reply")
    _numbers(r, "track_rates", 2, max_track_rate)
    _numbers(r, "estimate", 3)
    _numbers(r, "covariance", 6)
    if isinstance(r.nis, bool) or not isinstance(r.nis, (int, float)):
        raise ReplyError("nis", r.nis, "wrong_type", "a number (int or float)")
    if not math.isfinite(r.nis):
        raise ReplyError("nis", r.nis, "non_finite", "every number must be finite")
    own = declaration.mode_values() if declaration is not None else ()
    mode = _mode_value(r.mode, declaration)
    if isinstance(mode, str):
        declared = ", ".join(declaration.modes) if declaration is not None and declaration.modes else "none"
        raise ReplyError("mode", mode, "bad_mode", f"a mode name must be one the agent declared (declared: {declared})")
    if isinstance(mode, bool) or not isinstance(mode, int):
        raise ReplyError("mode", mode, "wrong_type", "an int, one of mrv_agent.Mode, or a declared mode's name")
    if mode not in AGENT_MODES and mode not in own:
        raise ReplyError("mode", mode, "bad_mode", "mode must be 0-4, 7 or one the agent declared, and beacon 0 or 1")
    if r.beacon not in (0, 1):  # True and False are 1 and 0
        raise ReplyError("beacon", r.beacon, "bad_mode", "beacon must be 0 or 1")
    if isinstance(r.update_dim, bool) or not isinstance(r.update_dim, int) or not 0 <= r.update_dim <= 3:
        raise ReplyError("update_dim", r.update_dim, "wrong_type", "an int from 0 to 3")
    m = r.message
    if not isinstance(m, (bytes, bytearray, memoryview)):
        raise ReplyError("message", m, "wrong_type", "bytes (b\"...\"), empty for none")
    if len(m) > message_bytes:
        raise ReplyError(
            "message", f"{len(m)} bytes", "message_too_long", f"at most comms.message_bytes = {message_bytes} bytes"
        )
    return mode


def _mode_value(mode, declaration):
    """A reply's mode as its ``Command.mode`` value: a declared mode's name by its value."""
    if isinstance(mode, str) and declaration is not None and mode in declaration.modes:
        return declaration.mode(mode)
    return mode


class Reply:
    """What ``step`` returns for one tick: the track rates to apply over ``[t_k, t_{k+1}]``
    and what the world records (beacon, mode, estimate, covariance, NIS, and the agent's own
    declared values in ``telemetry``)."""

    __slots__ = ("track_rates", "beacon", "mode", "estimate", "covariance", "nis", "update_dim", "message", "telemetry")

    def __init__(
        self,
        track_rates=(0.0, 0.0),
        beacon=False,
        mode=p.Mode.BLIND,
        estimate=(0.0, 0.0, 0.0),
        covariance=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        nis=0.0,
        update_dim=0,
        message=b"",
        telemetry=None,
    ):
        self.track_rates = track_rates
        self.beacon = beacon
        self.mode = mode
        #: ``(x̂, ŷ, θ̂)``.
        self.estimate = estimate
        #: Upper triangle of ``P``: xx, xy, xθ, yy, yθ, θθ.
        self.covariance = covariance
        self.nis = nis
        self.update_dim = update_dim
        #: The payload for the neighbours (``comms``; at most ``spec.message_bytes`` bytes).
        self.message = message
        #: The agent's declared values this tick, ``{name: number}`` (``mrv_agent.declare``);
        #: a value not given is recorded as missing.
        self.telemetry = telemetry


class Start:
    """One MRV's start, from the spec: true pose, initial estimate and ``P₀`` diagonal."""

    __slots__ = ("id", "parked", "pose", "estimate", "covariance_diagonal")

    def __init__(self, d):
        self.id = d["id"]
        self.parked = d["parked"]
        self.pose = tuple(d["pose"])
        self.estimate = tuple(d["estimate"])
        self.covariance_diagonal = tuple(d["covariance_diagonal"])


class Spec:
    """The run spec (``mrv/<run>/spec.json``): run token, protocol, build, scenario, starts."""

    def __init__(self, raw: bytes):
        d = json.loads(raw)
        self.raw = d
        self.protocol = d["protocol"]
        self.run_token = d["run_token"]
        self.build = d["build"]
        self.world_pid = d["world_pid"]
        self.scenario_hash = d["scenario_hash"]
        self.wake = d["wake"]
        self.dt = d["dt"]
        self.ticks = d["ticks"]
        self.mrv_count = d["mrv_count"]
        #: A reply with a larger ``|track rate|`` is dropped by the world (rad/s).
        self.max_track_rate = d.get("max_track_rate", math.inf)
        #: ``comms.message_bytes``: the longest ``Reply.message``; 0: messages are off.
        self.message_bytes = d.get("message_bytes", 0)
        #: The resolved scenario (variant applied) as a dict: ``spec.scenario["control"]["k1"]``.
        self.scenario = d["scenario"]
        self.mrvs = [Start(m) for m in d["mrvs"]]


class Wake:
    """The run's wake policy (``block``, ``spin``, ``yield:US``, ``hybrid:US``)."""

    def __init__(self, text: str):
        kind, _, us = text.partition(":")
        # The world resolves `auto` before it writes the spec.
        if kind == "barrier":
            # Its countdown needs an atomic decrement in shared memory, which Python lacks.
            raise Refused(
                f"the world runs `--wake {text}`, which only the built-in agents speak; "
                "start the world with --wake block, yield:20000 or spin (a world that starts "
                "its agents with --agent-command never chooses the barrier itself)"
            )
        if kind not in ("block", "spin", "yield", "hybrid"):
            raise Refused(f"the spec's wake policy `{text}` is not one this kit knows")
        self.kind = kind
        self.budget_s = int(us) / 1e6 if us else 0.0


def namespace_config(run: str):
    """The iceoryx2 configuration of run ``run`` (prefix, root path, no dead-node scans)."""
    cfg = iox2.config.default()
    g = cfg.global_cfg
    g.prefix = iox2.FileName.new(f"mrv_{run}_")
    g.root_path = iox2.Path.new(f"/dev/shm/mrv_{run}_root/")
    g.node.cleanup_dead_nodes_on_creation = False
    g.node.cleanup_dead_nodes_on_destruction = False
    g.service.cleanup_dead_nodes_on_open = False
    return cfg


_HELD_LOCKS = {}
#: Configurations made before a fork server forked, by run.
_CONFIGS = {}


def hold_run_lock(run: str) -> None:
    """Holds ``/dev/shm/mrv_<run>_lock`` shared for the rest of the process, as every Rust
    process of a run does from before its first file: ``swarm clean`` removes a run's files only
    while it holds that lock alone, so it never takes a file of a starting agent."""
    if run in _HELD_LOCKS:
        return
    import fcntl

    path = f"/dev/shm/mrv_{run}_lock"
    while True:
        fd = os.open(path, os.O_CREAT | os.O_WRONLY, 0o644)
        fcntl.flock(fd, fcntl.LOCK_SH)
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            _HELD_LOCKS[run] = fd
            return
        # A clean (or the run's end) removed the file while we waited: lock the new one.
        os.close(fd)


def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def _world_alive(pid: int, is_parent: bool) -> bool:
    if is_parent and os.getppid() != pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (OSError, IndexError):
        return True


def _log(who: str, msg: str) -> None:
    try:
        print(f"{who}: {msg}", file=sys.stderr, flush=True)
    except (BrokenPipeError, OSError):  # the world that read our stderr is gone
        pass


class _Stop:
    def __init__(self):
        self.flag = False
        self.signum = None

    def __call__(self, sig, _frame):
        self.flag = True
        self.signum = sig


_USAGE = f"""usage: AGENT [--run R] [--id I | --ids A..B] [--join-timeout S]

An mrv-swarm agent process (docs/protocol.md).
  --run R            run id (default: ${RUN_ENV})
  --id I             MRV id (default: ${ID_ENV})
  --ids A..B         the MRVs A to B in this one process, each with its own ports and step
                     (default: ${IDS_ENV}, which --agents-per-process sets)
  --join-timeout S   seconds to wait for the world (default 60)"""


class Args:
    """The agent's command line: ``--run``, ``--id`` or ``--ids`` (``ids``: the MRVs this
    process answers for), ``--join-timeout``."""

    __slots__ = ("run", "id", "ids", "join_timeout", "parent_pid")


def _usage_error(msg: str):
    print(f"{_USAGE}\nerror: {msg}", file=sys.stderr)
    sys.exit(EXIT_REFUSED)


def _id_range(text: str, name: str):
    """``A..B`` (or one id) as the list ``A..=B``; a usage error names ``name``."""
    first, dots, last = text.partition("..")
    try:
        a, b = int(first), int(last if dots else first)
        if a < 0 or b < a:
            raise ValueError
    except ValueError:
        _usage_error(f"{name} {text}: expected A..B with 0 <= A <= B, or an MRV id")
    return list(range(a, b + 1))


def _parse_args(argv) -> Args:
    # Not argparse: its import costs 20 ms per process, 0.8 s of CPU for a swarm of 40.
    a = Args()
    a.run, a.id, a.ids, a.join_timeout = os.environ.get(RUN_ENV), None, None, "60"
    parent = os.environ.get(PARENT_ENV)
    a.parent_pid = int(parent) if parent and parent.isdigit() else None
    it = iter(argv)
    for flag in it:
        if flag in ("-h", "--help"):
            print(_USAGE)
            sys.exit(0)
        name, eq, value = flag.partition("=")
        if name not in ("--run", "--id", "--ids", "--join-timeout"):
            _usage_error(f"unknown argument `{flag}`")
        if not eq:
            value = next(it, None)
            if value is None:
                _usage_error(f"{name}: expected a value")
        setattr(a, name[2:].replace("-", "_"), value)
    env_ids = os.environ.get(IDS_ENV)
    if a.ids is not None:
        a.ids = _id_range(a.ids, "--ids")
    elif env_ids and (a.id is None or a.id == env_ids.partition("..")[0]):
        # The world hosts several MRVs here (--agents-per-process): `--id {id}` names the first.
        a.ids = _id_range(env_ids, f"${IDS_ENV}")
    else:
        a.id = a.id if a.id is not None else os.environ.get(ID_ENV)
        if a.id is None:
            _usage_error(f"--run and --id are required (or ${RUN_ENV} and ${ID_ENV}, as `swarm run --agent-command` sets)")
        a.ids = _id_range(a.id, "--id")[:1] if a.id.isdigit() else _usage_error(
            f"--id {a.id}: expected an MRV id (an integer >= 0)"
        )
    a.id = a.ids[0]
    if a.run is None:
        _usage_error(f"--run and --id are required (or ${RUN_ENV} and ${ID_ENV}, as `swarm run --agent-command` sets)")
    if not 1 <= len(a.run) <= 20 or any(not (c.islower() or c.isdigit() or c == "-") for c in a.run):
        _usage_error(f"--run {a.run}: expected 1 to 20 characters of a-z, 0-9 and -")
    try:
        a.join_timeout = float(a.join_timeout)
        if not a.join_timeout > 0:
            raise ValueError
    except ValueError:
        _usage_error(f"--join-timeout {a.join_timeout}: expected seconds > 0")
    return a


class Agent:
    """One joined agent: its node, ports and spec. ``run`` drives it; tools may use it directly."""

    _PORTS = ("publisher", "subscriber", "inbox_subscriber", "listener", "notifier", "_spec_sub")
    _SERVICES = ("_command_svc", "_sensor_svc", "_inbox_svc", "_wake_svc", "_world_wake_svc", "_spec_service")

    def __init__(self, run: str, mrv: int, stop: _Stop):
        self.run, self.id, self.stop = run, mrv, stop
        hold_run_lock(run)
        self.cfg = _CONFIGS.get(run) or namespace_config(run)
        for name in self._PORTS + self._SERVICES:
            setattr(self, name, None)
        self.node = (
            iox2.NodeBuilder.new()
            .config(self.cfg)
            .name(iox2.NodeName.new(f"agent-{mrv}"))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        parent = os.environ.get(PARENT_ENV)
        self.parent = int(parent) if parent and parent.isdigit() else None

    def join(self, join_timeout: float):
        """Reads the spec (waiting up to ``join_timeout`` for the world), checks the protocol
        version and the id, and opens this MRV's ports. A fork of a fork server has the spec
        its server was given by the world (``_GIVEN_SPEC``), and opens the spec service only
        when it needs the next run's."""
        given = _GIVEN_SPEC if _GIVEN_SPEC is not None and _GIVEN_SPEC_RUN == self.run else None
        self._take(given if given is not None else self._read_spec(join_timeout))
        self.world_is_parent = self.parent == self.spec.world_pid
        self._open_ports()

    def _take(self, spec: "Spec"):
        """Takes ``spec`` as this agent's run, refused when it cannot be joined."""
        run, mrv = self.run, self.id
        if spec.protocol != p.PROTOCOL_VERSION:
            raise Refused(
                f"the world of run `{run}` speaks protocol {spec.protocol}, "
                f"this agent speaks protocol {p.PROTOCOL_VERSION}; refusing to join"
            )
        if not 0 <= mrv < spec.mrv_count:
            raise Refused(f"--id {mrv}: run `{run}` has MRVs 0..{spec.mrv_count - 1}")
        start = spec.mrvs[mrv]
        if start.parked:
            raise Refused(f"--id {mrv}: MRV {mrv} of run `{run}` is parked and runs no agent")
        self.spec, self.start, self.wake = spec, start, Wake(spec.wake)

    def _service(self, name: str):
        return self.node.service_builder(iox2.ServiceName.new(name))

    def _read_spec(self, timeout: float) -> Spec:
        name = f"mrv/{self.run}/spec.json"
        started, pause, sub = time.monotonic(), 0.002, None
        while True:
            if self.stop.flag or (self.parent is not None and os.getppid() != self.parent):
                raise _GaveUp()
            if sub is None:
                try:
                    svc = self._service(name).publish_subscribe(iox2.Slice[ctypes.c_uint8]).open()
                    sub = svc.subscriber_builder().create()
                    self._spec_service, self._spec_sub = svc, sub
                except iox2.PublishSubscribeOpenError:
                    pass
            if sub is not None:
                sample = sub.receive()
                if sample is not None:
                    s = sample.payload()
                    raw = ctypes.string_at(s.as_ptr(), s.len())
                    sample.delete()
                    try:
                        return Spec(raw)
                    except (ValueError, KeyError) as e:
                        raise Refused(f"the spec of run `{self.run}` is not one this kit reads ({e!r})") from e
            if time.monotonic() - started > timeout:
                what = "offered no spec" if sub is not None else "did not start"
                raise Refused(f"the world of run `{self.run}` {what} within {timeout:.0f} s (--join-timeout)")
            time.sleep(pause)
            pause = min(pause * 2, 0.05)

    def _open_ports(self):
        r, i = self.run, self.id
        self._command_svc = self._service(f"mrv/{r}/agent/{i}/command").publish_subscribe(p.Command).open()
        try:
            self.publisher = self._command_svc.publisher_builder().create()
        except iox2.PublisherCreateError as e:
            self._notify_refused()
            raise Refused(f"MRV {i} of run `{r}` already has an agent ({e}); refusing to be a second one") from e
        self._sensor_svc = self._service(f"mrv/{r}/agent/{i}/sensors").publish_subscribe(p.SensorSample).open()
        self.subscriber = self._sensor_svc.subscriber_builder().create()
        if self.spec.message_bytes > 0:
            self._inbox_svc = self._service(f"mrv/{r}/agent/{i}/inbox").publish_subscribe(p.Inbox).open()
            self.inbox_subscriber = self._inbox_svc.subscriber_builder().create()
        self._wake_svc = self._service(f"mrv/{r}/agent/{i}/wake").event().open()
        self.listener = self._wake_svc.listener_builder().create()
        self._world_wake_svc = self._service(f"mrv/{r}/world/wake").event().open()
        self.notifier = self._world_wake_svc.notifier_builder().create()
        self._my_event = iox2.EventId.new(i + 1)

    def _notify_refused(self):
        # From a node named `refused-I`, held a moment: the world counts a refusal only while
        # such a node is alive (docs/protocol.md, "Handshake").
        try:
            node = (
                iox2.NodeBuilder.new()
                .config(self.cfg)
                .name(iox2.NodeName.new(f"refused-{self.id}"))
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
            svc = node.service_builder(iox2.ServiceName.new(f"mrv/{self.run}/world/wake")).event().open()
            svc.notifier_builder().create().notify_with_custom_event_id(iox2.EventId.new(0))
            time.sleep(0.5)
        except Exception:  # noqa: BLE001 - best effort: the world counts it if it can
            pass

    def _template(self, kind: int) -> p.Command:
        c = p.Command()
        c.header.run_token = self.spec.run_token
        c.header.protocol = p.PROTOCOL_VERSION
        c.header.sender = self.id
        c.header.kind = kind
        c.mode = p.Mode.BLIND
        return c

    def publish(self, command: p.Command) -> None:
        """Publishes a raw command as it is (for tools and tests; ``loop`` sends the answers)."""
        self.publisher.send_copy(command)

    def hello(self):
        c = self._template(p.KIND_HELLO)
        # This kit serves run after run on the same ports (the world's Next).
        c.header.flags = p.HEADER_SERVES_RUNS
        declaration = getattr(self, "declaration", None)
        if declaration is not None:
            # Just before the hello, on the same service: the world takes it with the hello.
            self.publisher.send_copy(declaration.wire(self.spec.run_token, self.id))
            c.header.flags |= p.HEADER_DECLARES
        c.pid = os.getpid()
        c.scenario_hash = self.spec.scenario_hash
        c.header.sent_ns = monotonic_ns()
        self.publisher.send_copy(c)
        self.notifier.notify_with_custom_event_id(self._my_event)

    def next_spec(self, timeout: float) -> None:
        """After the world's Next: reads the next run's spec (a new run token) from the spec
        service this agent joined with, checks it as ``join`` checked the first, and takes it."""
        token, started, pause = self.spec.run_token, time.monotonic(), 0.001
        while self._spec_sub is None:
            try:
                svc = self._service(f"mrv/{self.run}/spec.json").publish_subscribe(iox2.Slice[ctypes.c_uint8]).open()
                self._spec_service, self._spec_sub = svc, svc.subscriber_builder().create()
            except iox2.PublishSubscribeOpenError as e:
                raise Refused(f"the spec service of run `{self.run}` is gone ({e})") from e
        while True:
            raw = None
            sample = self._spec_sub.receive()
            while sample is not None:
                s = sample.payload()
                raw = ctypes.string_at(s.as_ptr(), s.len())
                sample.delete()
                sample = self._spec_sub.receive()
            if raw is not None:
                try:
                    spec = Spec(raw)
                except (ValueError, KeyError) as e:
                    raise Refused(f"the next spec of run `{self.run}` is not one this kit reads ({e!r})") from e
                if spec.run_token != token:
                    self._take(spec)
                    return
            if self.stop.flag or (self.parent is not None and os.getppid() != self.parent):
                raise _GaveUp()
            if time.monotonic() - started > timeout:
                raise Refused(
                    f"the world of run `{self.run}` said a next run follows but published no new spec within {timeout:.0f} s"
                )
            time.sleep(pause)
            pause = min(pause * 2, 0.02)

    def loop(self, step, on_error="hold") -> int:
        """Answers every tick until Stop (0), the world's death (3) or a signal (143); after
        the world's Next (another run follows on the same ports) it returns ``NEXT``.

        Every reply is checked (``check_reply``) before it is sent. When the step raises or
        its reply would be dropped, the error is said on stderr with the MRV and the tick, and
        ``on_error`` decides: ``"hold"`` sends the last valid reply again for this tick (the MRV
        holds its command, as a robot does when its controller misses a cycle) and the loop
        ends with 4 instead of 0 at Stop; ``"raise"`` ends the agent with the error (exit 1)."""
        return _serve([self], [self.answerer(step, on_error)])

    def answerer(self, step, on_error="hold"):
        """The function that answers one sample of this agent's with ``step`` (see ``loop``):
        ``None`` while the run goes on, else how the run ended (``EXIT_STOPPED``,
        ``EXIT_STEP_ERRORS`` or ``NEXT``)."""
        if on_error not in ("hold", "raise"):
            raise ValueError(f"on_error={on_error!r}: expected 'hold' or 'raise'")
        token, me, spec = self.spec.run_token, self.id, self.spec
        version = p.PROTOCOL_VERSION
        from_sample = p.SensorSample.from_address
        command_bytes = ctypes.c_char * ctypes.sizeof(p.Command)
        read_header, write_command = _SAMPLE_HEADER.unpack_from, _COMMAND.pack_into
        # The public wrappers check the payload type (typing.get_origin) on every call; the
        # service's type is fixed, so the bindings' own methods are called where they exist.
        loan_uninit = getattr(self.publisher, "__loan_uninit", None) or self.publisher.loan_uninit
        assume_init = getattr(iox2.SampleMutUninit, "__assume_init", None) or iox2.SampleMutUninit.assume_init
        notify, event = self.notifier.notify_with_custom_event_id, self._my_event
        self.ticks = self.ignored = self.errors = 0
        max_rate, message_bytes = spec.max_track_rate, spec.message_bytes
        inbox_for = _InboxReader(self.inbox_subscriber) if self.inbox_subscriber is not None else None
        declaration = getattr(step, "declaration", None)
        if declaration is not None and not isinstance(declaration, Declaration):
            raise Refused(f"MRV {me}: step.declaration = {declaration!r}: expected a mrv_agent.Declaration (mrv_agent.declare)")
        #: What ``hello`` declares for this run.
        self.declaration = declaration
        n_values = len(declaration.names) if declaration is not None else 0
        said_values = set()
        said = {}
        why_held = _HELD_REASONS.get
        # Before any valid reply: stand still. The newest tick answered (older are ignored).
        at = {"held": Reply(mode=p.Mode.STOPPED), "mode": p.Mode.STOPPED, "last_tick": -1}

        def answer(sample):
            received_ns = monotonic_ns()
            s = from_sample(sample.payload_ptr)
            run_token, protocol, tick, kind, wake_after = read_header(s)
            if run_token != token or protocol != version:
                self.ignored += 1
                return None
            if kind == p.KIND_STOP:
                if self.errors:
                    _log(
                        f"agent {me}",
                        f"{self.errors} tick{'s' if self.errors > 1 else ''} held the last valid reply"
                        f" after an error (exit {EXIT_STEP_ERRORS})",
                    )
                    return EXIT_STEP_ERRORS
                return EXIT_STOPPED
            if kind == p.KIND_NEXT:
                return NEXT
            if kind != p.KIND_SENSORS or tick <= at["last_tick"]:
                self.ignored += 1
                return None
            why = p.Held.NO
            if inbox_for is not None:
                s._inbox = inbox_for(tick)
            try:
                r = step(s)
                check_reply(r, max_rate, message_bytes, declaration)
                mode = _mode_value(r.mode, declaration)
                at["held"], at["mode"] = r, mode
            except Exception as e:  # noqa: BLE001 - a user's step may raise anything
                if on_error == "raise":
                    sample.delete()
                    raise StepFailed(me, tick, e) from e
                self.errors += 1
                _say_error(me, tick, e, said)
                # The world counts the hold (Command.held): it is in the results.
                why = why_held(getattr(e, "reason", None), p.Held.STEP_ERROR)
                r, mode = at["held"], at["mode"]
            if inbox_for is not None:
                s._inbox = None
                inbox_for.release()
            values = _NO_VALUES
            if n_values:
                values, problem = declaration.values_of(r.telemetry, said_values)
                if problem:
                    _log(f"agent {me}", f"MRV {me}, tick {tick}: {problem}; recorded as missing (said once), the reply sent")
                values = values + [0.0] * (p.MAX_VALUES - n_values)
            elif r.telemetry and "undeclared" not in said_values:
                said_values.add("undeclared")
                _log(
                    f"agent {me}",
                    f"MRV {me}, tick {tick}: reply.telemetry is given, but the step declares no values "
                    "(return mrv_agent.declare(step, values=[...]) from make_step); not sent (said once)",
                )
            loan = loan_uninit()
            w, e, c, m = r.track_rates, r.estimate, r.covariance, bytes(r.message)
            write_command(
                command_bytes.from_address(loan.payload_ptr), 0,
                token, version, 0, tick, me, p.KIND_COMMAND, monotonic_ns(),
                w[0], w[1], e[0], e[1], e[2], c[0], c[1], c[2], c[3], c[4], c[5],
                r.nis, r.update_dim, 1 if r.beacon else 0, mode, why, received_ns, 0, len(m), 0, m,
                n_values, *values,
            )  # fmt: skip
            assume_init(loan).send()
            if wake_after == p.WORLD_ID:
                notify(event)
            at["last_tick"] = tick
            self.ticks += 1
            return None

        answer.started = lambda: at["last_tick"] >= 0
        return answer

    def close(self):
        """Releases every port, service and the node; removes the run's files if no other
        process of the run is left (an agent that never met its world leaves nothing)."""
        for name in self._PORTS:
            port = getattr(self, name)
            if port is not None:
                port.delete()
                setattr(self, name, None)
        for name in self._SERVICES:
            setattr(self, name, None)
        self.node = None
        gc.collect()
        if _live_nodes(self.cfg) == 0:
            remove_run_files(self.run)


def _live_nodes(cfg) -> int:
    try:
        states = iox2.Node.list(iox2.ServiceType.Ipc, cfg)
    except Exception:  # noqa: BLE001 - unknown: assume somebody is there
        return 1
    return sum(1 for st in states if _is_alive(st))


def _is_alive(state) -> bool:
    return type(state).__name__.endswith("Alive") or isinstance(state, getattr(iox2.NodeState, "Alive", ()))


def remove_run_files(run: str) -> None:
    """Removes ``/dev/shm/mrv_<run>_*`` (call only when no process of the run is alive)."""
    import glob
    import shutil

    for f in glob.glob(f"/dev/shm/mrv_{run}_*"):
        if os.path.isdir(f):
            shutil.rmtree(f, ignore_errors=True)
        else:
            try:
                os.remove(f)
            except OSError:
                pass


def _serve(agents, answers) -> int:
    """Answers every sample of ``agents`` (one process's MRVs, each with its ``answerer``)
    until the world ends the run for all of them, it dies (3) or a signal (143). Several agents
    wait together: one wake-up for all of them, then every sample that came is answered."""
    first = agents[0]
    spec, stop, wake = first.spec, first.stop, first.wake
    receives = [a.subscriber.receive for a in agents]
    pending = [a.subscriber.has_samples for a in agents]
    ended = [None] * len(agents)
    last_check = time.monotonic()
    slice_ = iox2.Duration.from_millis(int(_LIVENESS_EVERY_S * 1000))
    block = _Blocker(agents, slice_)

    def has_samples():
        for has in pending:
            if has():
                return True
        return False

    while True:
        for i, receive in enumerate(receives):
            if ended[i] is not None:
                continue
            answer = answers[i]
            sample = receive()
            while sample is not None:
                code = answer(sample)
                if code is not None:
                    ended[i] = code
                    break
                sample = receive()
        if None not in ended:
            # The world ends every agent of a process alike; were it not so, a Stop wins.
            codes = [c for c in ended if c != NEXT]
            return max(codes) if codes else NEXT
        if stop.flag:
            return EXIT_SIGNALLED if _world_alive(spec.world_pid, first.world_is_parent) else EXIT_WORLD_GONE
        now = time.monotonic()
        if now - last_check >= _LIVENESS_EVERY_S:
            last_check = now
            if not _world_alive(spec.world_pid, first.world_is_parent):
                return EXIT_WORLD_GONE
        # Until the first sample every agent blocks (a swarm of pollers starves a world that
        # is still spawning); then the run's policy.
        kind = wake.kind if any(a.started() for a in answers) else "block"
        if kind == "spin":
            continue
        if kind in ("yield", "hybrid"):
            until = now + wake.budget_s
            idle = os.sched_yield if kind == "yield" else _nothing
            while not has_samples() and time.monotonic() < until and not stop.flag:
                idle()
            if has_samples():
                continue
        block()


class _Blocker:
    """Blocks until the world wakes an agent of the process, or a liveness slice passes. One
    agent waits on its listener; several on one WaitSet of their listeners. A sample is
    announced by a wake-up after it is published, so the wait cannot miss one; a wake-up of a
    sample already handled returns at once and the loop waits anew. A signal (SIGTERM, or the
    PDEATHSIG of a world that died) ends the wait before Python runs the handler; the loop's
    next turn reads the flag it set."""

    def __init__(self, agents, slice_):
        self.slice = slice_
        self.listeners = [a.listener for a in agents]
        self.waitset, self.guards = None, []
        if len(agents) > 1:
            self.waitset = (
                iox2.WaitSetBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
            )
            self.guards = [self.waitset.attach_notification(listener) for listener in self.listeners]

    def __call__(self):
        if self.waitset is None:
            try:
                self.listeners[0].timed_wait(self.slice)
            except iox2.ListenerWaitError as e:
                if "Interrupt" not in str(e):
                    raise
            return
        try:
            self.waitset.wait_and_process_with_timeout(self.slice)
        except iox2.WaitSetRunError as e:
            if "Interrupt" not in str(e):
                raise
        for listener in self.listeners:
            listener.try_wait()


class _InboxReader:
    """The inbox of the sample in hand: older ones are dropped, a newer one is kept for its own
    sample (the world publishes each tick's inbox just before its sample)."""

    def __init__(self, subscriber):
        self.receive, self.ahead, self.current = subscriber.receive, None, None
        self.view = p.Inbox.from_address

    def __call__(self, tick):
        while True:
            sample = self.ahead if self.ahead is not None else self.receive()
            self.ahead = None
            if sample is None:
                return None
            inbox = self.view(sample.payload_ptr)
            t = inbox.header.tick
            if t == tick:
                self.current = sample
                return inbox
            if t > tick:
                self.ahead = sample
                return None
            sample.delete()

    def release(self):
        """The step is done with the inbox: its shared memory goes back."""
        if self.current is not None:
            self.current.delete()
            self.current = None


class StepFailed(Exception):
    """The step raised, or returned a reply the world would drop (``on_error="raise"``)."""

    def __init__(self, mrv, tick, cause):
        self.mrv, self.tick, self.cause = mrv, tick, cause
        if isinstance(cause, ReplyError):
            text = str(cause.at(mrv, tick))
        else:
            text = f"MRV {mrv}, tick {tick}: step raised {type(cause).__name__}: {cause}"
        super().__init__(text)


def _say_error(mrv, tick, e, said):
    """The first ten errors of each kind in one line each (the first exception of a kind with
    its traceback), then silence for that kind (the count comes at the end). ``said`` counts
    the errors of each kind."""
    import traceback

    if isinstance(e, ReplyError):
        key = (e.field, e.reason)
        text = str(e.at(mrv, tick))
    else:
        key = type(e).__name__
        text = f"MRV {mrv}, tick {tick}: step raised {type(e).__name__}: {e}"
    said[key] = said.get(key, 0) + 1
    first = said[key] == 1
    if said[key] > 10:
        return
    if said[key] == 10:
        text += " (the last line of this kind; all are counted)"
    _log(f"agent {mrv}", f"{text}; holding the last valid reply")
    if first and not isinstance(e, ReplyError):
        traceback.print_exception(e, file=sys.stderr)


class _GaveUp(Exception):
    """SIGTERM, SIGINT or the death of the spawning world while waiting for the spec."""


def _nothing():
    pass


def _die_with_parent():
    parent = os.environ.get(PARENT_ENV)
    if not (parent and parent.isdigit()):
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass
    if os.getppid() != int(parent):
        raise _GaveUp()


PDB_ENV = "MRV_PDB"


def _debugged(step, me):
    """``$MRV_PDB=ID@TICK[:PORT]``: agent ID's step of the first tick from TICK on runs under
    pdb, served on 127.0.0.1:PORT (default 4444; ``nc 127.0.0.1 PORT`` is the debugger's
    terminal), from the step's first line; every other agent and tick as always. For
    ``swarm replay`` (docs/replay.md), whose world waits for the answer: give it a long
    ``--deadline-ms``."""
    value = os.environ.get(PDB_ENV)
    if not value:
        return step
    try:
        who, _, rest = value.partition("@")
        tick_text, _, port_text = rest.partition(":")
        who, at, port = int(who), int(tick_text), int(port_text or 4444)
    except ValueError:
        _log(f"agent {me}", f"${PDB_ENV}={value}: expected ID@TICK[:PORT] (e.g. 12@310); not debugging")
        return step
    if who != me:
        return step
    done = False

    def step_or_debug(s):
        nonlocal done
        if done or s.header.tick < at:
            return step(s)
        done = True
        import pdb
        import socket

        with socket.create_server(("127.0.0.1", port)) as server:
            _log(
                f"agent {me}",
                f"tick {s.header.tick}: pdb waits on 127.0.0.1:{port} (`nc 127.0.0.1 {port}`) before this tick's step",
            )
            conn, _ = server.accept()
        # Two files: pdb loses the commands it had buffered when one read-write pair serves both.
        with conn, conn.makefile("r") as commands, conn.makefile("w") as terminal:
            return pdb.Pdb(stdin=commands, stdout=terminal).runcall(step, s)

    return step_or_debug


def _serve_forks(a, stop):
    """The world offered this process to be the fork server of its program (``$MRV_FORK_SERVER``,
    stdin a Unix socket; docs/processes.md, "Fork servers"): what it imported (the kit,
    iceoryx2, the user's module and theirs) is loaded once, and each agent process is a fork of
    it, its own OS process as before. Answers ``fork A B`` (with the agent's stdout and stderr
    as a descriptor) by forking the process of MRVs ``A..B`` and saying ``forked A PID``, and
    reports each child's end (``exited PID HOW``). Returns only in a child, with its MRVs; the
    server itself exits when the world closes the socket, a signal stops it, or the world dies.
    A socket that is not one (the offer was not made this way) refuses nothing: the process is
    the agent of ``--id`` as without the offer."""
    import select
    import socket

    try:
        sock = socket.socket(fileno=os.dup(0))
        if sock.family != socket.AF_UNIX:
            raise OSError("not a Unix socket")
    except OSError:
        return a
    os.environ.pop(FORK_ENV, None)
    me = os.getpid()
    try:
        _die_with_parent()
    except _GaveUp:
        os._exit(EXIT_WORLD_GONE)
    try:
        sock.sendall(f"fork-server {me}\n".encode())
    except OSError:
        return a
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    # Done once here, inherited by every fork: the run's lock (one open file, held shared by
    # all) and the iceoryx2 configuration of the run's namespace.
    hold_run_lock(a.run)
    _CONFIGS[a.run] = namespace_config(a.run)
    # What start-up made is shared by every fork, page for page, until one writes to it.
    gc.freeze()
    children = set()
    # A request's descriptor comes with its line's first byte: both are queued until the
    # line is whole. `spec LEN` is followed by LEN bytes of the run's JSON spec.
    buf, queued, spec_len = b"", [], None

    def say(line):
        try:
            sock.sendall(line.encode())
        except OSError:
            pass

    def reap():
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                children.clear()
                return
            if pid == 0:
                return
            children.discard(pid)
            how = f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else f"exit {os.waitstatus_to_exitcode(status)}"
            say(f"exited {pid} {how}\n")

    global _GIVEN_SPEC, _GIVEN_SPEC_RUN
    while not stop.flag:
        try:
            ready, _, _ = select.select([sock, wake_r], [], [], _LIVENESS_EVERY_S)
        except InterruptedError:
            ready = []
        if wake_r in ready:
            try:
                os.read(wake_r, 512)
            except BlockingIOError:
                pass
        reap()
        if os.getppid() == 1 or (a.parent_pid is not None and os.getppid() != a.parent_pid):
            break  # the world is gone
        if sock not in ready:
            continue
        try:
            data, fds, _, _ = socket.recv_fds(sock, 65536, 64)
        except OSError:
            break
        if not data:
            break  # the world closed the offer
        buf += data
        queued.extend(fds)
        out = queued
        while True:
            if spec_len is not None:
                if len(buf) < spec_len:
                    break
                raw, buf, spec_len = buf[:spec_len], buf[spec_len:], None
                try:
                    _GIVEN_SPEC, _GIVEN_SPEC_RUN = Spec(raw), a.run
                except (ValueError, KeyError):
                    _GIVEN_SPEC = None  # its forks read the spec themselves
                continue
            if b"\n" not in buf:
                break
            line, buf = buf.split(b"\n", 1)
            words = line.decode(errors="replace").split()
            if len(words) == 2 and words[0] == "spec" and words[1].isdigit():
                spec_len = int(words[1])
                continue
            if len(words) != 3 or words[0] != "fork" or not out:
                continue
            fd = out.pop(0)
            try:
                first, last = int(words[1]), int(words[2])
            except ValueError:
                os.close(fd)
                continue
            try:
                pid = os.fork()
            except OSError as e:
                os.close(fd)
                say(f"failed {first} {e}\n")
                continue
            if pid == 0:
                return _forked(a, sock, fd, (wake_r, wake_w), out, first, last, me)
            os.close(fd)
            children.add(pid)
            say(f"forked {first} {pid}\n")
    # Gone, stopped or closed: the forks end with this server (their PDEATHSIG).
    os._exit(0)


def _forked(a, sock, fd, wake, unused, first, last, server):
    """The child side of a fork: the process of MRVs ``first..last``, its output ``fd``, and
    no part of the server's conversation; it dies with the server (which dies with the world)."""
    signal.set_wakeup_fd(-1)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    sock.close()
    for f in (*wake, *unused):
        os.close(f)
    os.setpgid(0, 0)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = os.fdopen(1, "w", buffering=1, closefd=False)
    sys.stderr = os.fdopen(2, "w", buffering=1, closefd=False)
    # This process's parent is the server now: it watches that one, as it would the world.
    os.environ[PARENT_ENV] = str(server)
    os.environ[ID_ENV] = str(first)
    if last > first:
        os.environ[IDS_ENV] = f"{first}..{last}"
    else:
        os.environ.pop(IDS_ENV, None)
    a.ids, a.id = list(range(first, last + 1)), first
    # Every fork has the server's command line; its name tells them apart (`ps -o comm`,
    # `pgrep -x "agent 7"`, /proc/PID/comm; 15 bytes at most).
    name = f"agent {first}" if last == first else f"agents {first}..{last}"
    try:
        ctypes.CDLL(None).prctl(_PR_SET_NAME, name.encode()[:15])
    except (OSError, AttributeError):
        pass
    return a


def run(make_step, argv=None, on_error="hold") -> None:
    """Runs one MRV agent (or the MRVs of ``--ids``) until the world ends it, then exits.

    ``make_step(spec, start)`` is called once per run, after joining, with the run's ``Spec``
    and this MRV's ``Start``; it returns ``step(sample) -> Reply``, called once per tick with a
    ctypes view of the ``SensorSample`` in shared memory (valid only during the call). A
    ``make_step(spec, start, agent)`` also gets the joined ``Agent`` (``agent.publish``).
    Monte Carlo's warm agents serve run after run: each run calls ``make_step`` anew, so an
    agent keeps nothing from one run to the next but what its module holds (``swarm mc
    --cold`` checks that it holds nothing that matters).

    The run id and MRV id come from ``--run`` and ``--id`` (``--ids A..B`` for several MRVs in
    this process, each with its own ports and step) or from ``$MRV_RUN``, ``$MRV_ID`` and
    ``$MRV_IDS`` (what ``swarm run --agent-command`` sets). ``on_error`` is ``Agent.loop``'s:
    ``"hold"`` (the default) or ``"raise"``.
    """
    a = _parse_args(sys.argv[1:] if argv is None else argv)
    stop = _Stop()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if os.environ.get(FORK_ENV):
        # The world asked this process to be its fork server: it returns here only in a child,
        # as the agent of the MRVs the world asked for.
        a = _serve_forks(a, stop)
    who = f"agent {a.ids[0]}" if len(a.ids) == 1 else f"agents {a.ids[0]}..{a.ids[-1]}"
    agents, message, last = [], None, None
    code_of = getattr(make_step, "__code__", None)
    wants_agent = code_of is not None and code_of.co_argcount >= 3
    # The except clauses only note what happened: the traceback (which holds the frames, and so
    # the ports) is gone before `close` releases them.
    try:
        _die_with_parent()
        for mrv in a.ids:
            agents.append(Agent(a.run, mrv, stop))
        for agent in agents:
            agent.join(a.join_timeout)
        while True:
            answers = []
            for agent in agents:
                step = make_step(agent.spec, agent.start, agent) if wants_agent else make_step(agent.spec, agent.start)
                answers.append(agent.answerer(_debugged(step, agent.id), on_error))
            # What start-up made (modules, the spec, the step's closure) lives to the end: out of
            # the collector's sight, a collection walks only what the ticks allocate.
            gc.freeze()
            for agent in agents:
                agent.hello()
            last = agents[0].spec
            code = _serve(agents, answers)
            if code != NEXT:
                break
            for agent in agents:
                agent.next_spec(a.join_timeout)
        if code == EXIT_WORLD_GONE:
            message = f"the world of run `{a.run}` (pid {last.world_pid}) is gone; exiting"
        elif code == EXIT_SIGNALLED:
            message = "terminated by signal"
    except _GaveUp:
        code = EXIT_SIGNALLED if stop.flag else EXIT_WORLD_GONE
        message = "terminated by signal" if stop.flag else "the world that started this agent is gone; exiting"
    except Refused as e:
        code, message = EXIT_REFUSED, str(e)
    except StepFailed as e:
        import traceback

        traceback.print_exception(e.cause, file=sys.stderr)
        code, message = EXIT_STEP_FAILED, f"{e} (on_error='raise'; exiting)"
    if code == EXIT_SIGNALLED and stop.signum == signal.SIGINT:
        # Ctrl-C is 130, as for every swarm mode; SIGTERM (how a world ends its agents) is 143.
        code = EXIT_INTERRUPTED
    if message:
        _log(who, message)
    if code == EXIT_WORLD_GONE:
        # Nobody is left to talk to: go at once (closing the ports and the interpreter's own
        # teardown cost forty agents together most of half a second); `swarm clean` removes
        # what the killed world left, ours included.
        os._exit(code)
    for agent in agents:
        agent.close()
    sys.exit(code)
