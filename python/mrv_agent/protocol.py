"""The wire protocol's messages as ctypes structures (docs/protocol.md, ipc/src/msg.rs).

The constants, enums and structures are ``layout``, generated from the Rust definitions
(``swarm protocol --emit python``; a test fails when the checked-in file differs); this module
adds the helpers, and the ``struct`` formats the kit reads and writes with, computed from the
same layout.
"""

import ctypes
import struct

from . import layout as _layout
from .layout import (  # noqa: F401 (re-exported)
    AGENT_MODES,
    FIX,
    FIX_POSITION,
    FIX_RANGE,
    HEADER_DECLARES,
    HEADER_SERVES_RUNS,
    MAX_MESSAGE_BYTES,
    MAX_NEIGHBOURS,
    MAX_VALUES,
    NO_WAKE,
    ODOMETRY,
    PROTOCOL_VERSION,
    TARGET_IN_RANGE,
    TRUTH,
    WIRE_HYPOTHESES,
    WORLD_ID,
    Declaration,
    Exit,
    Header,
    Held,
    Hypothesis,
    Inbox,
    Kind,
    Message,
    Mode,
    ModeName,
    NeighbourObs,
    Order,
    ValueName,
)

# Header.kind, by their older names.
KIND_SENSORS = Kind.SENSORS
KIND_STOP = Kind.STOP
KIND_NEXT = Kind.NEXT
KIND_ORDER = Kind.ORDER  # world -> its Zenoh bridges only; an agent never receives it
KIND_COMMAND = Kind.COMMAND
KIND_HELLO = Kind.HELLO
KIND_GONE = Kind.GONE  # a Zenoh bridge -> world only
KIND_DECLARE = Kind.DECLARE

_CODES = {ctypes.c_uint8: "B", ctypes.c_uint32: "I", ctypes.c_uint64: "Q", ctypes.c_double: "d"}
# A byte array reads and writes as one ``bytes`` value (a message's payload), not N integers.
_ARRAY_CODES = {ctypes.c_uint8: "s"}


def _field(cls, dotted: str):
    """Offset and ctypes type of ``a.b`` in ``cls``."""
    offset, ty = 0, cls
    for name in dotted.split("."):
        f = getattr(ty, name)
        offset += f.offset
        ty = dict(ty._fields_)[name]
    return offset, ty


def struct_of(cls, names, whole=False) -> struct.Struct:
    """A little-endian ``struct`` format that reads or writes the fields ``names`` (dotted for
    nested ones, in offset order) of ``cls`` and skips the bytes between them (and after the
    last, if ``whole``): one call instead of a ctypes access per field."""
    parts, at = ["<"], 0
    for name in names:
        offset, ty = _field(cls, name)
        if offset < at:
            raise ValueError(f"{cls.__name__}.{name}: fields out of order")
        if offset > at:
            parts.append(f"{offset - at}x")
        if issubclass(ty, ctypes.Array):
            parts.append(f"{ty._length_}{_ARRAY_CODES.get(ty._type_, _CODES[ty._type_])}")
        else:
            parts.append(_CODES[ty])
        at = offset + ctypes.sizeof(ty)
    if whole and ctypes.sizeof(cls) > at:
        parts.append(f"{ctypes.sizeof(cls) - at}x")
    return struct.Struct("".join(parts))


class SensorSample(_layout.SensorSample):
    """World → agent, once per tick: everything the MRV senses."""

    def has(self, flag: int) -> bool:
        return self.flags & flag != 0

    @property
    def fix_age(self) -> int:
        """Ticks since the fix (or ``truth``) was observed: 0 without a sensing delay."""
        return self.header.tick - self.fix_tick

    @property
    def neighbours_age(self) -> int:
        """Ticks since the neighbour list (ranges, bearings, beacons) was observed."""
        return self.header.tick - self.neighbours_tick

    @property
    def target_age(self) -> int:
        """Ticks since the target detection (``TARGET_IN_RANGE``) was made."""
        return self.header.tick - self.target_tick

    def messages(self) -> list:
        """The neighbours' messages delivered with this sample (``comms``), in the order of the
        neighbour list, as ``(sender_id, payload_bytes)``; empty when messages are off or none
        came."""
        return [(i, b) for i, b in self.messages_by_neighbour() if b is not None]

    def messages_by_neighbour(self) -> list:
        """One ``(neighbour_id, payload_bytes or None)`` per entry of ``neighbours(sample)``, in
        its order: what each neighbour sent this tick, if anything reached this MRV."""
        inbox = getattr(self, "_inbox", None)
        if inbox is None:
            return [(n[3], None) for n in neighbours(self)]
        return inbox_messages(inbox)

    def valid_neighbours(self):
        """The valid observations as ctypes views (clamped to the array, whatever
        ``n_neighbours`` says). ``neighbours(sample)`` is the fast way to read them all."""
        return self.neighbours[: min(self.n_neighbours, MAX_NEIGHBOURS)]


class Command(_layout.Command):
    """Agent → world, once per tick (and once as the hello). An agent with one Gaussian leaves
    ``n_hypotheses`` 0 and the fields after it zero."""


_NEIGHBOUR_FIELDS = ("range", "ahead", "left", "id", "beacon")
_NEIGHBOURS_OFFSET = SensorSample.neighbours.offset
_one_neighbour = struct_of(NeighbourObs, _NEIGHBOUR_FIELDS, whole=True).format[1:]
_neighbour_formats = [struct.Struct("<" + _one_neighbour * n) for n in range(MAX_NEIGHBOURS + 1)]


def neighbours(sample: SensorSample) -> list:
    """The valid neighbour observations of ``sample`` as ``(range, ahead, left, id, beacon)``
    tuples, in the sample's order (not sorted by range), decoded in one call from the sample's memory (39 neighbours: 16 µs, against
    36 µs reading the ctypes fields one by one)."""
    n = min(sample.n_neighbours, MAX_NEIGHBOURS)
    if n == 0:
        return []
    flat = _neighbour_formats[n].unpack_from(memoryview(sample), _NEIGHBOURS_OFFSET)
    return list(zip(*[iter(flat)] * len(_NEIGHBOUR_FIELDS)))


_MESSAGE = struct.Struct("<IIQ%ds" % MAX_MESSAGE_BYTES)
assert _MESSAGE.size == ctypes.sizeof(Message)
_MESSAGES_OFFSET = Inbox.messages.offset


def inbox_messages(inbox) -> list:
    """``(neighbour_id, payload_bytes or None)`` for each entry of an ``Inbox`` view."""
    n = min(inbox.n_messages, MAX_NEIGHBOURS)
    view = memoryview(inbox).cast("B")[_MESSAGES_OFFSET : _MESSAGES_OFFSET + n * _MESSAGE.size]
    return [(sender, payload[:length] if length else None) for sender, length, _, payload in _MESSAGE.iter_unpack(view)]


def layout() -> dict:
    """Sizes and field offsets of every message, for the layout test."""
    out = {}
    for t in (Header, NeighbourObs, SensorSample, Hypothesis, Command, ValueName, ModeName, Declaration, Message, Inbox):
        out[t.__name__] = {
            "size": ctypes.sizeof(t),
            "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
        }
    return out
