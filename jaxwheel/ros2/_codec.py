"""Faster cyclonedds codecs for a few message fields and structs; the same bytes (issue 22).

cyclonedds' Python serialiser walks every member of every struct, and every element of a
sequence, in Python, holding the GIL (CPU times below). Two swaps of its machines, checked
byte for byte against rosbags by tests/ros2/test_ros2_messages.py:

- :func:`octets`: a ``uint8[]``/``int8[]`` field encoded and decoded as ``bytes`` (u32 length,
  the octets; the same in XCDR1 and XCDR2), as cyclonedds' own ``bytes`` type does;
- :func:`flatten` (XCDR1 only, ROS 2's representation; XCDR2 keeps cyclonedds' own): a struct whose leaves are all primitives of one size (Time, Point, Pose,
  Twist, Transform, ...) packed and unpacked with one ``struct`` call: no padding can fall
  between such leaves once the first is aligned. A last string leaf after 4-byte ones (Header)
  is packed with them too: its u32 length is one more 4-byte value.

Measured (CPU time per message): a 480 kB PointCloud2 as a sequence of ints 19.7 ms to
serialise and 8.1 ms to decode, as bytes 0.12 ms and 0.19 ms (decode + to an (N, 3) array); a
200-pose nav_msgs/Path 4.2 ms and 4.8 ms before flattening, 1.3 ms and 2.0 ms after; a 200-pose
PoseArray 2.3 ms -> 0.46 ms to serialise.
"""

import operator

from cyclonedds.idl._machinery import (
    BytesMachine,
    InstanceMachine,
    KeyEnabled,
    PrimitiveMachine,
    StringMachine,
    StructMachine,
)
from cyclonedds.idl._support import DeserializeKind, SerializeKind


def octets(cls: type, field_name: str) -> None:
    """Encode and decode ``cls.field_name`` (a sequence of 8-bit ints) as ``bytes``."""
    idl = cls.__idl__
    idl.populate()
    for machine in (idl.v1_machine, idl.v2_machine):
        machine.members_machines[field_name] = BytesMachine()


def _leaves(machine, prefix=""):
    """[(dotted name, struct code, size)] of a struct machine's primitive leaves, or None."""
    out = []
    for name, member in machine.members_machines.items():
        if isinstance(member, PrimitiveMachine):
            out.append((prefix + name, member.code, member.size))
        elif isinstance(member, StringMachine) and member.bound is None:
            out.append((prefix + name, "str", 4))
        elif isinstance(member, InstanceMachine) and isinstance(
                member.type.__idl__.v1_machine, StructMachine):
            inner = _leaves(member.type.__idl__.v1_machine, f"{prefix}{name}.")
            if inner is None:
                return None
            out.extend(inner)
        else:
            return None
    return out


def _builder(machine):
    """values iterator -> a new instance of the machine's struct (members in field order)."""
    subs = [_builder(member.type.__idl__.v1_machine) if isinstance(member, InstanceMachine)
            else None for member in machine.members_machines.values()]
    cls = machine.type
    if not any(subs):
        n = len(subs)
        return lambda values: cls(*[next(values) for _ in range(n)])
    return lambda values: cls(*[sub(values) if sub else next(values) for sub in subs])


class FlatStructMachine(StructMachine):
    """A StructMachine that packs its samples with one struct format (keys: the original's)."""

    def __init__(self, original: StructMachine, leaves) -> None:
        self.__dict__.update(original.__dict__)
        self.flat_string = leaves[-1][1] == "str"  # a last string leaf: its length goes last
        numbers = leaves[:-1] if self.flat_string else leaves
        self.flat_code = "".join(code for _, code, _ in numbers) + ("I" if self.flat_string else "")
        self.flat_size = sum(size for _, _, size in leaves)
        self.flat_align = leaves[0][2]
        self.flat_get = operator.attrgetter(*(name for name, _, _ in leaves))
        self.flat_build = _builder(original)

    # key_enabled's default is StructMachine's: a key (de)serialisation of a top-level sample
    # (DDS's notice that a writer left or unregistered) passes none, and None failed its assert
    def serialize(self, buffer, value, serialize_kind=SerializeKind.DataSample,
                  key_enabled=KeyEnabled.InKeylist):
        if serialize_kind != SerializeKind.DataSample:
            return super().serialize(buffer, value, serialize_kind, key_enabled)
        buffer.align(self.flat_align)
        values = self.flat_get(value)
        if not self.flat_string:
            buffer.write_multi(self.flat_code, self.flat_size, *values)
            return
        text = values[-1].encode("utf-8") + b"\0"
        buffer.write_multi(self.flat_code, self.flat_size, *values[:-1], len(text))
        buffer.write_bytes(text)

    def deserialize(self, buffer, deserialize_kind=DeserializeKind.DataSample,
                    key_enabled=KeyEnabled.InKeylist):
        if deserialize_kind != DeserializeKind.DataSample:
            return super().deserialize(buffer, deserialize_kind, key_enabled)
        buffer.align(self.flat_align)
        values = buffer.read_multi(self.flat_code, self.flat_size)
        if self.flat_string:
            text = buffer.read_bytes(values[-1])
            values = (*values[:-1], text[:-1].decode("utf-8"))
        return self.flat_build(iter(values))


def _flat(leaves) -> bool:
    """Leaves one struct format can hold: one size; a string only last, after 4-byte ones."""
    if not leaves or len(leaves) < 2 or len({size for _, _, size in leaves}) != 1:
        return False
    return all(code != "str" for _, code, _ in leaves[:-1])


def flatten(cls: type) -> bool:
    """Give ``cls`` a :class:`FlatStructMachine` if :func:`_flat` holds for its leaves."""
    idl = cls.__idl__
    idl.populate()
    machine = idl.v1_machine
    if isinstance(machine, FlatStructMachine) or not isinstance(machine, StructMachine):
        return False
    leaves = _leaves(machine)
    if not _flat(leaves):
        return False
    idl.v1_machine = FlatStructMachine(machine, leaves)
    return True
