"""Messages to and from CDR without rclpy's conversion: FixedLayout packs, FlatReader reads.

rclpy's publish converts a Python message into C field by field before Fast CDR serializes
it, and filling the message costs a checked setattr per field: for the estimator's
FlipperEstimate (two sides of 14 fields) the two cost more than the model itself
(docs/benchmarks.md, "Round 6"). A publisher also takes bytes already serialized and sends
them as they are. When every string of a message is fixed (the estimator's frame ids), every
field's offset is known once, and the message is its numbers packed in field order after the
encapsulation header (classic CDR, little-endian: each number aligned to its size, counted
from the end of the header; a string is its uint32 length with the NUL, then its bytes and
the NUL). test/test_fixed_cdr.py holds every byte but padding to rclpy's serializer.
"""

import importlib
import struct
from types import SimpleNamespace

from rosidl_parser.definition import AbstractString, Array, BasicType, NamespacedType

ENCAPSULATION = b'\x00\x01\x00\x00'   # CDR_LE, no options
# rosidl basic type -> struct code (size = alignment in classic CDR).
CODES = {'boolean': '?', 'octet': 'B', 'uint8': 'B', 'char': 'B', 'int8': 'b',
         'uint16': 'H', 'int16': 'h', 'uint32': 'I', 'int32': 'i', 'uint64': 'Q',
         'int64': 'q', 'float': 'f', 'double': 'd'}


def _fields(msg_type):
    """Yield (name, kind) per field in CDR order; TypeError for a sequence.

    kind: a nested message class, 'string', or (struct code, array size or None).
    """
    for name, kind in zip(msg_type.get_fields_and_field_types(), msg_type.SLOT_TYPES):
        if isinstance(kind, NamespacedType):
            yield name, getattr(importlib.import_module('.'.join(kind.namespaces)), kind.name)
        elif isinstance(kind, AbstractString):
            yield name, 'string'
        elif isinstance(kind, Array) and isinstance(kind.value_type, BasicType):
            yield name, (CODES[kind.value_type.typename], kind.size)
        elif isinstance(kind, BasicType):
            yield name, (CODES[kind.typename], None)
        else:
            raise TypeError(f'{msg_type.__name__}.{name}: {kind} has no flat CDR layout '
                            '(a sequence?)')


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
        for name, kind in _fields(msg_type):
            path = (*prefix, name)
            if kind == 'string':
                self._add_string('.'.join(path))
            elif isinstance(kind, tuple):
                code, size = kind
                self._add_number(code, size or 1)
                self._plan.append((path, size))
            else:
                self._add_message(kind, path)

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


class FlatReader:
    """Read a message of a type without sequences from its CDR: nested namespaces by field.

    The other direction, for a taken message (a subscription with raw=True): rclpy's take
    builds the generated Python message, each sub-message by its own checked __init__,
    which cost servo_driver's command lane more than the rest of a command's path
    (docs/benchmarks.md, "Round 6"). Strings may be any length here; what cannot be read
    (short, or a string without its NUL) raises ValueError.
    """

    def __init__(self, msg_type) -> None:
        self._type = msg_type
        self._fields = self._plan(msg_type)

    def read(self, data: bytes) -> SimpleNamespace:
        """Return the message's fields (SimpleNamespace, nested); ValueError if malformed."""
        if data[:2] != ENCAPSULATION[:2]:
            raise ValueError(f'{self._type.__name__}: not little-endian CDR '
                             f'(encapsulation {bytes(data[:4]).hex()})')
        try:
            message, _ = self._read(self._fields, memoryview(data)[len(ENCAPSULATION):], 0)
        except (struct.error, UnicodeDecodeError, IndexError) as error:
            raise ValueError(f'{self._type.__name__}: malformed CDR ({error})') from error
        return message

    @classmethod
    def _plan(cls, msg_type) -> list[tuple[str, object]]:
        """Return (name, its numbers' packed form | 'string' | a nested plan) per field."""
        return [(name, kind if kind == 'string' else cls._numbers(*kind)
                 if isinstance(kind, tuple) else cls._plan(kind))
                for name, kind in _fields(msg_type)]

    @staticmethod
    def _numbers(code: str, count: int | None) -> tuple[struct.Struct, int, bool]:
        """Return a numeric field's packed form, its alignment and whether it is an array."""
        return struct.Struct(f'<{count or 1}{code}'), struct.calcsize(code), count is not None

    @classmethod
    def _read(cls, plan, view, offset: int) -> tuple[SimpleNamespace, int]:
        fields = {}
        for name, kind in plan:
            if isinstance(kind, list):
                fields[name], offset = cls._read(kind, view, offset)
            elif kind == 'string':
                offset += -offset % 4
                (length,) = struct.unpack_from('<I', view, offset)
                end = offset + 4 + length
                if length < 1 or view[end - 1] != 0:
                    raise struct.error(f'string field {name} without its NUL')
                fields[name] = bytes(view[offset + 4:end - 1]).decode()
                offset = end
            else:
                packed, alignment, array = kind
                offset += -offset % alignment
                values = packed.unpack_from(view, offset)
                fields[name] = values if array else values[0]
                offset += packed.size
        return SimpleNamespace(**fields), offset
