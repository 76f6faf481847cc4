"""Reading the project's YAML files: errors that name the file and the field, schemas at load.

The schemas (flipper_control/schemas/*.schema.json, JSON Schema 2020-12) own every type and
physical range of the config files; jsonschema checks them, so editors that understand JSON
Schema (the YAML language server) can use the same files. Cross-field rules (min < max,
unique channels) stay in the loaders.
"""

from functools import cache
import json
import math
import os
from pathlib import Path

from jsonschema import Draft202012Validator
from jsonschema.exceptions import best_match
import yaml

SCHEMA_DIR = Path(__file__).parent / 'schemas'
# No config file of ours comes near this; nine nested levels of nine aliases (a "billion
# laughs") do, and walking them in the loaders ran for minutes before gait_phase died.
MAX_YAML_VALUES = 100_000


class YamlAliasBomb(yaml.YAMLError):
    """A document whose aliases expand past MAX_YAML_VALUES values."""

    problem = f'its aliases expand to over {MAX_YAML_VALUES:,} values (refused)'
    problem_mark = None


def safe_load(text: str) -> object:
    """yaml.safe_load, refusing a document that expands past MAX_YAML_VALUES values."""
    document = yaml.safe_load(text)
    pending, seen = [document], 0
    while pending:   # count with aliases expanded, as the loaders will walk it
        value = pending.pop()
        seen += 1
        if seen > MAX_YAML_VALUES:
            raise YamlAliasBomb(YamlAliasBomb.problem)
        if isinstance(value, dict):
            pending.extend(value.values())
        elif isinstance(value, list):
            pending.extend(value)
    return document


def package_share() -> Path:
    """Return the package data root: the source tree if run from it, else the installed share."""
    source_tree = Path(__file__).resolve().parents[1]
    if (source_tree / 'config').is_dir():
        return source_tree
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('flipper_control'))


def config_dir() -> Path:
    """Return config/ ($FLIPPER_CONFIG_DIR if set), from package_share()."""
    env = os.environ.get('FLIPPER_CONFIG_DIR')
    return Path(env) if env else package_share() / 'config'


@cache
def validator(schema: str) -> Draft202012Validator:
    """Return the validator of schemas/<schema>.schema.json (checked once, cached)."""
    document = json.loads((SCHEMA_DIR / f'{schema}.schema.json').read_text())
    Draft202012Validator.check_schema(document)
    return Draft202012Validator(document)


def field_path(parts) -> str:
    """joints.left_spread_servo.speed from a jsonschema path; 'top level' for the document."""
    return '.'.join(str(part) for part in parts) or 'top level'


def non_finite(document: object, parts: tuple = ()) -> tuple | None:
    """Path of the first NaN or inf (a JSON Schema range lets NaN through), else None."""
    if isinstance(document, float) and not math.isfinite(document):
        return parts
    children = (document.items() if isinstance(document, dict)
                else enumerate(document) if isinstance(document, list) else ())
    for key, value in children:
        found = non_finite(value, (*parts, key))
        if found is not None:
            return found
    return None


def check_schema(document: object, schema: str, where: str, error_type: type[Exception]) -> None:
    """Raise error_type '<where>: <field>: <what is wrong>' for the most relevant violation."""
    bad = non_finite(document)
    if bad is not None:
        raise error_type(f'{where}: {field_path(bad)}: must be a finite number')
    error = best_match(validator(schema).iter_errors(document))
    if error is not None:
        raise error_type(f'{where}: {field_path(error.absolute_path)}: {error.message}'
                         f'{_number_as_text_hint(error.instance)}')


def _number_as_text_hint(value: object) -> str:
    """PyYAML reads YAML 1.1, where 1e-9 (no dot) is text; say so, it is a classic."""
    if not isinstance(value, str):
        return ''
    try:
        float(value)
    except ValueError:
        return ''
    return f' (YAML 1.1 reads {value} as text: write a dot and a signed exponent, e.g. 1.0e+6)'


def yaml_problem(error: yaml.YAMLError) -> str:
    """One line for a YAML syntax error: 'not valid YAML (line N): <problem>'."""
    mark = getattr(error, 'problem_mark', None)
    where = f' (line {mark.line + 1})' if mark else ''
    return f'not valid YAML{where}: {getattr(error, "problem", None) or "syntax error"}'


def read_yaml(path: Path, error_type: type[Exception], what: str,
              schema: str | None = None) -> object:
    """Parse a YAML file (and check it against a schema); errors name the file."""
    try:
        document = safe_load(path.read_text())
    except OSError as error:
        raise error_type(f'{path}: cannot read {what}: {error.strerror}') from error
    except yaml.YAMLError as error:
        raise error_type(f'{path}: {yaml_problem(error)}') from error
    except UnicodeDecodeError as error:
        raise error_type(f'{path}: cannot read {what}: not UTF-8 text') from error
    if schema is not None:
        check_schema(document, schema, str(path), error_type)
    return document
