"""An agent's own values and modes (docs/your-agent.md, "Values and modes of your own").

A ``Declaration`` names up to ``MAX_VALUES`` values (with units) that every reply may carry in
``Reply(telemetry={...})``, and up to ``MAX_DECLARED_MODES`` modes of the agent's own, sent
as ``Reply(mode="follows_relay")``. The world records them (``run.bin``, ``telemetry.csv``,
``summary.json``); a bad value is recorded as missing and never holds the reply.

The rules are the world's (``ipc/src/telemetry.rs``), checked here first so that a bad
declaration fails where it is made, naming the entry and what was expected.
"""

import ctypes
import math

from . import protocol as p

MAX_VALUES = p._layout.MAX_VALUES
MAX_DECLARED_MODES = p._layout.MAX_DECLARED_MODES
FIRST_DECLARED_MODE = p._layout.FIRST_DECLARED_MODE
VALUE_NAME_BYTES = p._layout.VALUE_NAME_BYTES
MODE_NAME_BYTES = p._layout.MODE_NAME_BYTES
UNIT_BYTES = p._layout.UNIT_BYTES
#: telemetry.csv's own columns.
RESERVED_VALUE_NAMES = ("tick", "time", "id")
_BUILTIN_MODES = {name.lower() for name in vars(p.Mode) if name.isupper()}


class DeclarationError(ValueError):
    """A declaration the world would refuse: names the entry, its value and what was expected."""


def _name_ok(name, limit):
    return (
        isinstance(name, str)
        and 1 <= len(name.encode()) <= limit
        and name[0].isascii()
        and name[0].islower()
        and all(c.isascii() and (c.islower() or c.isdigit() or c == "_") for c in name)
    )


def _unit_ok(unit):
    return (
        isinstance(unit, str)
        and len(unit.encode()) <= UNIT_BYTES
        and all(0x20 <= ord(c) < 0x7F and c not in ',"' for c in unit)
    )


class Declaration:
    """Values and modes of the agent's own. ``values``: names, ``(name, unit)`` pairs or a
    ``{name: unit}`` dict, in the order the commands carry them; ``modes``: names (mode
    ``FIRST_DECLARED_MODE + k`` is ``modes[k]``)."""

    __slots__ = ("names", "units", "modes", "_index")

    def __init__(self, values=(), modes=()):
        if isinstance(values, dict):
            values = list(values.items())
        pairs = [(v, "") if isinstance(v, str) else tuple(v) for v in values]
        if len(pairs) > MAX_VALUES:
            raise DeclarationError(f"values: {len(pairs)} values, at most {MAX_VALUES}")
        modes = list(modes)
        if len(modes) > MAX_DECLARED_MODES:
            raise DeclarationError(f"modes: {len(modes)} modes, at most {MAX_DECLARED_MODES}")
        for k, pair in enumerate(pairs):
            if len(pair) != 2:
                raise DeclarationError(f"values[{k}] = {pair!r}: expected a name or a (name, unit) pair")
        self.names = [n for n, _ in pairs]
        self.units = [u for _, u in pairs]
        self.modes = modes
        self._check("values", self.names, VALUE_NAME_BYTES)
        self._check("modes", self.modes, MODE_NAME_BYTES)
        for k, (name, unit) in enumerate(pairs):
            if name in RESERVED_VALUE_NAMES:
                raise DeclarationError(f"values[{k}].name {name!r}: tick, time and id are telemetry.csv's own columns")
            if not _unit_ok(unit):
                raise DeclarationError(
                    f"values[{k}].unit {unit!r}: expected at most {UNIT_BYTES} bytes of printable ASCII without , or \""
                )
        for k, m in enumerate(self.modes):
            if m in _BUILTIN_MODES:
                raise DeclarationError(f"modes[{k}].name {m!r}: a built-in mode's name (sees_target, follows_beacon, …)")
        self._index = {n: k for k, n in enumerate(self.names)}

    @staticmethod
    def _check(entry, names, limit):
        seen = {}
        for k, n in enumerate(names):
            if not _name_ok(n, limit):
                raise DeclarationError(
                    f"{entry}[{k}].name {n!r}: expected 1 to {limit} bytes of a-z, 0-9 and _, starting with a letter"
                )
            if n in seen:
                raise DeclarationError(f"{entry}[{k}].name {n!r} is also {entry}[{seen[n]}]'s: every name once")
            seen[n] = k

    def mode(self, name):
        """The ``Command.mode`` of declared mode ``name`` (``KeyError`` if it is none)."""
        return FIRST_DECLARED_MODE + self.modes.index(name)

    def mode_values(self):
        """The mode values of this declaration's own modes."""
        return range(FIRST_DECLARED_MODE, FIRST_DECLARED_MODE + len(self.modes))

    def wire(self, run_token, sender):
        """The ``Declaration`` message, as the command-sized sample the command service carries."""
        d = p._layout.Declaration()
        d.header.run_token = run_token
        d.header.protocol = p.PROTOCOL_VERSION
        d.header.sender = sender
        d.header.kind = p.Kind.DECLARE
        d.n_values = len(self.names)
        d.n_modes = len(self.modes)
        for k, (n, u) in enumerate(zip(self.names, self.units)):
            ctypes.memmove(ctypes.addressof(d.values[k]), n.encode(), len(n.encode()))
            ctypes.memmove(ctypes.addressof(d.values[k]) + VALUE_NAME_BYTES, u.encode(), len(u.encode()))
        for k, m in enumerate(self.modes):
            ctypes.memmove(ctypes.addressof(d.modes[k]), m.encode(), len(m.encode()))
        return p.Command.from_buffer_copy(bytes(d))

    def values_of(self, telemetry, said):
        """``Reply.telemetry`` (a ``{name: number}`` dict, or ``None``) as the command's values:
        NaN for a value not given this tick; a bad entry is NaN too and goes into ``said`` (a
        set of the problems already said) with the line to say, once each."""
        out = [math.nan] * len(self.names)
        if telemetry is None:
            return out, None
        if not isinstance(telemetry, dict):
            return out, self._once(said, ("type",), f"reply.telemetry = {telemetry!r}: expected a dict of name: number")
        line = None
        for name, v in telemetry.items():
            k = self._index.get(name)
            if k is None:
                declared = ", ".join(self.names) or "none"
                line = line or self._once(
                    said, ("name", name), f"reply.telemetry[{name!r}]: not a declared value (declared: {declared})"
                )
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                line = line or self._once(
                    said, ("type", name), f"reply.telemetry[{name!r}] = {v!r}: expected a number (NaN for none)"
                )
            elif math.isinf(v):
                line = line or self._once(
                    said, ("inf", name), f"reply.telemetry[{name!r}] = {v!r}: expected a finite number or NaN"
                )
            else:
                out[k] = float(v)
        return out, line

    @staticmethod
    def _once(said, key, text):
        if key in said:
            return None
        said.add(key)
        return text


def declare(step, values=(), modes=()):
    """Returns ``step`` declaring ``values`` and ``modes`` (see ``Declaration``): what
    ``make_step`` returns for an agent whose replies carry ``telemetry`` or modes of its own."""
    step.declaration = values if isinstance(values, Declaration) else Declaration(values, modes)
    return step
