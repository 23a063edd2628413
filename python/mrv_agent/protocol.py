"""The wire protocol's messages as ctypes structures (docs/protocol.md, ipc/src/msg.rs).

The layouts are checked against the Rust ones by ``tests/python.rs`` (sizes and every offset),
so a change to ``ipc/src/msg.rs`` that is not made here fails the tests.
"""

import ctypes
import struct

#: The protocol version this kit speaks (``Header.protocol``, the spec's ``"protocol"``).
PROTOCOL_VERSION = 5

#: ``Header.sender`` of the world.
WORLD_ID = 0xFFFF_FFFF
#: ``SensorSample.wake_after`` when the world polls and needs no wake-up.
NO_WAKE = 0xFFFF_FFFE
#: Neighbour observations in a sample (the valid ones are at the front).
MAX_NEIGHBOURS = 64

# Header.kind
KIND_SENSORS = 1
KIND_STOP = 2
KIND_ORDER = 3  # world -> its Zenoh bridges only; an agent never receives it
KIND_COMMAND = 16
KIND_HELLO = 17
KIND_GONE = 18  # a Zenoh bridge -> world only

# SensorSample.flags
ODOMETRY = 1 << 0
FIX = 1 << 1
FIX_POSITION = 1 << 2
FIX_RANGE = 1 << 3
TARGET_IN_RANGE = 1 << 4
TRUTH = 1 << 5


class Mode:
    """``Command.mode``: what the MRV's controller did this tick."""

    SEES_TARGET = 0
    FOLLOWS_BEACON = 1
    BLIND = 2
    PRESCRIBED = 3
    STOPPED = 4
    SEARCHING = 7


class Header(ctypes.Structure):
    """Carried by every message (40 bytes)."""

    _fields_ = [
        ("run_token", ctypes.c_uint64),
        ("protocol", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("tick", ctypes.c_uint64),
        ("sender", ctypes.c_uint32),
        ("kind", ctypes.c_uint32),
        ("sent_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrv::Header"


class NeighbourObs(ctypes.Structure):
    """One neighbour as the MRV senses it, in its body frame (32 bytes)."""

    _fields_ = [
        ("range", ctypes.c_double),
        ("ahead", ctypes.c_double),
        ("left", ctypes.c_double),
        ("id", ctypes.c_uint32),
        ("beacon", ctypes.c_uint8),
        ("_pad", ctypes.c_uint8 * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrv::NeighbourObs"


class SensorSample(ctypes.Structure):
    """World → agent, once per tick: everything the MRV senses (2,184 bytes)."""

    _fields_ = [
        ("header", Header),
        ("time", ctypes.c_double),
        ("odometry", ctypes.c_double * 2),
        ("fix_position", ctypes.c_double * 2),
        ("fix_range", ctypes.c_double),
        ("fix_heading", ctypes.c_double),
        ("truth", ctypes.c_double * 3),
        ("flags", ctypes.c_uint32),
        ("n_neighbours", ctypes.c_uint32),
        ("wake_after", ctypes.c_uint32),
        ("recipient", ctypes.c_uint32),
        ("neighbours", NeighbourObs * MAX_NEIGHBOURS),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrv::SensorSample"

    def has(self, flag: int) -> bool:
        return self.flags & flag != 0

    def valid_neighbours(self):
        """The valid observations as ctypes views (clamped to the array, whatever
        ``n_neighbours`` says). ``neighbours(sample)`` is the fast way to read them all."""
        return self.neighbours[: min(self.n_neighbours, MAX_NEIGHBOURS)]


_NEIGHBOURS_OFFSET = 136
_NEIGHBOUR_FIELDS = 5
_neighbour_formats = [struct.Struct("<" + "dddIB3x" * n) for n in range(MAX_NEIGHBOURS + 1)]


def neighbours(sample: SensorSample) -> list:
    """The valid neighbour observations of ``sample`` as ``(range, ahead, left, id, beacon)``
    tuples, nearest first, decoded in one call from the sample's memory (39 neighbours: 16 µs, against
    36 µs reading the ctypes fields one by one)."""
    n = min(sample.n_neighbours, MAX_NEIGHBOURS)
    if n == 0:
        return []
    flat = _neighbour_formats[n].unpack_from(memoryview(sample), _NEIGHBOURS_OFFSET)
    return list(zip(*[iter(flat)] * _NEIGHBOUR_FIELDS))


#: Hypotheses a ``Command`` carries (``estimator.kind = gsf``).
WIRE_HYPOTHESES = 8


class Hypothesis(ctypes.Structure):
    """One hypothesis of a Gaussian-sum estimator (32 bytes)."""

    _fields_ = [
        ("estimate", ctypes.c_double * 3),
        ("weight", ctypes.c_double),
    ]


class Command(ctypes.Structure):
    """Agent → world, once per tick (and once as the hello) (504 bytes). An agent with one
    Gaussian leaves ``n_hypotheses`` 0 and the fields after it zero."""

    _fields_ = [
        ("header", Header),
        ("track_rates", ctypes.c_double * 2),
        ("estimate", ctypes.c_double * 3),
        ("covariance", ctypes.c_double * 6),
        ("nis", ctypes.c_double),
        ("update_dim", ctypes.c_uint32),
        ("beacon", ctypes.c_uint8),
        ("mode", ctypes.c_uint8),
        ("_pad", ctypes.c_uint8 * 2),
        ("received_ns", ctypes.c_uint64),
        ("pid", ctypes.c_uint32),
        ("_pad2", ctypes.c_uint32),
        ("scenario_hash", ctypes.c_uint64),
        ("n_hypotheses", ctypes.c_uint32),
        ("_pad3", ctypes.c_uint32),
        ("mixture", ctypes.c_double * 3),
        ("mixture_covariance", ctypes.c_double * 6),
        ("hypotheses", Hypothesis * WIRE_HYPOTHESES),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrv::Command"


def layout() -> dict:
    """Sizes and field offsets of every message, for the layout test."""
    out = {}
    for t in (Header, NeighbourObs, SensorSample, Hypothesis, Command):
        out[t.__name__] = {
            "size": ctypes.sizeof(t),
            "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
        }
    return out
