"""mrv-swarm agents in Python: write ``step(sample) -> Reply``, the kit does the protocol.

    import mrv_agent as mrv

    def make_step(spec, start):
        def step(s):                       # s: SensorSample, read in place
            return mrv.Reply(track_rates=(0.1, 0.1), mode=mrv.Mode.PRESCRIBED)
        return step

    mrv.run(make_step)                     # --run R --id I, or $MRV_RUN / $MRV_ID

See docs/protocol.md for the messages and docs/your-agent.md for running it.
"""

from .kit import (
    Agent,
    Refused,
    Reply,
    ReplyError,
    Spec,
    Start,
    StepFailed,
    check_reply,
    namespace_config,
    remove_run_files,
    run,
)
from .protocol import (
    FIX,
    FIX_POSITION,
    FIX_RANGE,
    MAX_MESSAGE_BYTES,
    MAX_NEIGHBOURS,
    NO_WAKE,
    ODOMETRY,
    PROTOCOL_VERSION,
    TARGET_IN_RANGE,
    TRUTH,
    WORLD_ID,
    Command,
    Header,
    Held,
    Inbox,
    Message,
    Mode,
    NeighbourObs,
    SensorSample,
    inbox_messages,
    neighbours,
)
from .telemetry import MAX_DECLARED_MODES, MAX_VALUES, Declaration, DeclarationError, declare

__all__ = [
    "Agent",
    "Command",
    "Declaration",
    "DeclarationError",
    "FIX",
    "FIX_POSITION",
    "FIX_RANGE",
    "Header",
    "Held",
    "Inbox",
    "MAX_DECLARED_MODES",
    "MAX_MESSAGE_BYTES",
    "MAX_NEIGHBOURS",
    "MAX_VALUES",
    "Message",
    "Mode",
    "NO_WAKE",
    "NeighbourObs",
    "ODOMETRY",
    "PROTOCOL_VERSION",
    "Refused",
    "Reply",
    "ReplyError",
    "SensorSample",
    "Spec",
    "Start",
    "StepFailed",
    "TARGET_IN_RANGE",
    "TRUTH",
    "WORLD_ID",
    "check_reply",
    "declare",
    "namespace_config",
    "inbox_messages",
    "neighbours",
    "remove_run_files",
    "run",
]
