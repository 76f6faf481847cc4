"""Full ros2msg definition text, as rosbag2 stores it, from the installed .msg files.

The text of the top-level type, then for each nested type (depth first, once each) a line
of 80 '=' and 'MSG: pkg/Type' followed by its text. The .msg files are found through the
ament index (share/<pkg>/msg/<Type>.msg), never copied into this code.
"""

from functools import lru_cache
import json
from pathlib import Path
import re

from flipper_control.bag.errors import DefinitionError

SEPARATOR = '=' * 80
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
GENERATED_KINDS = ('action', 'srv')   # their sub-messages (e.g. Swim_FeedbackMessage)
_ARRAY = re.compile(r'(\[[^\]]*\])$')


def split_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type')."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise DefinitionError(f'not a message type name: {type_name!r} (expected pkg/msg/Type)')


def _share(package: str, name: str) -> Path:
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError as error:
        raise DefinitionError(f'package {package} is not in the ament index (AMENT_PREFIX_PATH)'
                              f'; cannot define {package}/msg/{name}') from error


@lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """Look up the RIHS01 type hash of pkg/msg/Type in the .json rosidl installs.

    rosbag2 Jazzy stores it as type_description_hash; '' when the package ships no .json
    (packages built before Iron).
    """
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] in GENERATED_KINDS:   # pkg/action/Swim_FeedbackMessage
        package, kind, name = parts
        path = _share(package, name) / kind / f'{name.split("_")[0]}.json'
    else:
        package, name = split_type(type_name)
        kind, path = 'msg', _share(package, name) / 'msg' / f'{name}.json'
    try:
        hashes = json.loads(path.read_text()).get('type_hashes', [])
    except (OSError, ValueError):
        return ''
    wanted = f'{package}/{kind}/{name}'
    return next((h['hash_string'] for h in hashes if h.get('type_name') == wanted), '')


def is_generated_type(type_name: str) -> bool:
    """Tell whether a type is generated from a .action or .srv (no .msg text to store)."""
    parts = type_name.split('/')
    return len(parts) == 3 and parts[1] in GENERATED_KINDS


@lru_cache(maxsize=256)
def msg_text(package: str, name: str) -> str:
    """Read the installed .msg text of package/name."""
    path = _share(package, name) / 'msg' / f'{name}.msg'
    if not path.is_file():
        raise DefinitionError(f'{path} not found: no message {package}/msg/{name}')
    return path.read_text()


def field_types(text: str, package: str) -> list[tuple[str, str]]:
    """(package, Type) of every non-primitive field of a .msg text, in order."""
    nested = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        type_token = line.split()[0]   # constants and defaults are always primitives
        base = _ARRAY.sub('', type_token).split('<=')[0]
        if base in PRIMITIVES:
            continue
        if base == 'Header':
            nested.append(('std_msgs', 'Header'))
        elif '/' in base:
            nested.append(split_type(base))
        else:
            nested.append((package, base))
    return nested


def _with_dependencies(text: str, package: str) -> str:
    """Append each nested type's text (depth first, once each) after its separator line."""
    parts, seen = [text.rstrip('\n')], set()
    stack = list(reversed(field_types(parts[0], package)))
    while stack:
        dependency = stack.pop()
        if dependency in seen:
            continue
        seen.add(dependency)
        nested = msg_text(*dependency).rstrip('\n')
        parts.append(f'{SEPARATOR}\nMSG: {dependency[0]}/{dependency[1]}\n{nested}')
        stack.extend(reversed(field_types(nested, dependency[0])))
    return '\n'.join(parts) + '\n'


@lru_cache(maxsize=256)
def full_definition(type_name: str) -> str:
    """Build the rosbag2 / Foxglove 'ros2msg' schema text for pkg/msg/Type."""
    package, name = split_type(type_name)
    return _with_dependencies(msg_text(package, name), package)


@lru_cache(maxsize=64)
def service_definitions(type_name: str) -> tuple[str, str]:
    """Build the ros2msg texts of pkg/srv/Type's request and response (split at '---')."""
    parts = type_name.split('/')
    if len(parts) != 3 or parts[1] != 'srv':
        raise DefinitionError(f'not a service type name: {type_name!r} (expected pkg/srv/Type)')
    package, _, name = parts
    path = _share(package, name) / 'srv' / f'{name}.srv'
    if not path.is_file():
        raise DefinitionError(f'{path} not found: no service {type_name}')
    request, response = (re.split(r'^---\s*$', path.read_text(), maxsplit=1,
                                  flags=re.MULTILINE) + [''])[:2]
    return (_with_dependencies(request.strip('\n'), package).lstrip('\n'),
            _with_dependencies(response.strip('\n'), package).lstrip('\n'))
