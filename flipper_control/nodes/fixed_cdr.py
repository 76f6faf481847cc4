"""A message serialized in one struct.pack: CDR of a type whose strings never change.

rclpy's publish converts a Python message into C field by field before Fast CDR serializes
it, and filling the message costs a checked setattr per field: for the estimator's
FlipperEstimate (two sides of 14 fields) the two cost more than the model itself
(docs/benchmarks.md, "Round 6"). A publisher also takes bytes already serialized and sends
them as they are. When every string of a message is fixed (the estimator's frame ids), every
field's offset is known once, and the message is its numbers packed in field order after the
encapsulation header (classic CDR, little-endian: each number aligned to its size, counted
from the end of the header; a string is its uint32 length with the NUL, then its bytes and
the NUL). test/test_fixed_cdr.py holds every byte to rclpy's own serialize_message.
"""

import importlib
import struct

from rosidl_parser.definition import AbstractString, Array, BasicType, NamespacedType

ENCAPSULATION = b'\x00\x01\x00\x00'   # CDR_LE, no options
# rosidl basic type -> struct code (size = alignment in classic CDR).
CODES = {'boolean': '?', 'octet': 'B', 'uint8': 'B', 'char': 'B', 'int8': 'b',
         'uint16': 'H', 'int16': 'h', 'uint32': 'I', 'int32': 'i', 'uint64': 'Q',
         'int64': 'q', 'float': 'f', 'double': 'd'}


class FixedLayout:
    """One message type's CDR with fixed strings, packed from nested values in one call.

    strings: 'header.frame_id' -> its value, for every string field of the type. The values
    to pack are nested mappings by field name (a sub-message's mapping under its name, a
    fixed array as a sequence); strings are not among them.
    """

    def __init__(self, msg_type, strings: dict[str, str]) -> None:
        self._format, self._plan = ['<'], []   # struct codes; (path, array size or None)
        self._size = 0
        self.padding: list[int] = []   # offsets of padding bytes in a packed message (zeros)
        self._strings = dict(strings)
        self._add_message(msg_type, ())
        if self._strings:
            raise TypeError(f'{msg_type.__name__} has no string field {sorted(self._strings)}')
        self._struct = struct.Struct(''.join(self._format))

    def pack(self, values: dict) -> bytes:
        """Return the serialized message (what rclpy's serialize_message would give)."""
        numbers = []
        for step in self._plan:
            if not isinstance(step, tuple):
                numbers.append(step)   # a fixed string's length or bytes
                continue
            path, size = step
            value = values
            for name in path:
                value = value[name]
            if size is None:
                numbers.append(value)
            elif len(value) == size:
                numbers.extend(value)
            else:
                raise ValueError(f'{".".join(path)} has {len(value)} values, not {size}')
        return ENCAPSULATION + self._struct.pack(*numbers)

    def _add_message(self, msg_type, prefix: tuple[str, ...]) -> None:
        for name, kind in zip(msg_type.get_fields_and_field_types(), msg_type.SLOT_TYPES):
            path = (*prefix, name)
            if isinstance(kind, NamespacedType):
                module = importlib.import_module('.'.join(kind.namespaces))
                self._add_message(getattr(module, kind.name), path)
            elif isinstance(kind, AbstractString):
                self._add_string('.'.join(path))
            elif isinstance(kind, Array) and isinstance(kind.value_type, BasicType):
                self._add_number(CODES[kind.value_type.typename], kind.size)
                self._plan.append((path, kind.size))
            elif isinstance(kind, BasicType):
                self._add_number(CODES[kind.typename], 1)
                self._plan.append((path, None))
            else:
                raise TypeError(f'{".".join(path)}: {kind} has no fixed layout (a sequence?)')

    def _add_number(self, code: str, count: int) -> None:
        size = struct.calcsize(code)
        self._pad(size)
        self._format.append(f'{count}{code}')
        self._size += size * count

    def _add_string(self, path: str) -> None:
        if path not in self._strings:
            raise TypeError(f'string field {path} has no fixed value')
        encoded = self._strings.pop(path).encode() + b'\x00'
        self._add_number('I', 1)
        self._plan.append(len(encoded))
        self._format.append(f'{len(encoded)}s')
        self._plan.append(encoded)
        self._size += len(encoded)

    def _pad(self, alignment: int) -> None:
        padding = -self._size % alignment
        if padding:
            self._format.append(f'{padding}x')
            start = len(ENCAPSULATION) + self._size
            self.padding += range(start, start + padding)
            self._size += padding
