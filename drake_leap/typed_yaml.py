"""Reading a small YAML file safely, for the typed loaders of the scenario and the hardware config: a
bounded read, text only, no tags, a mapping at the top, and every problem in one line naming the file.

A leaf module (it imports nothing of drake_leap), so that both ``scenario`` and ``hardware.config``
use it. Values are then typed by Drake's ``yaml_load_typed`` and checked field by field (``check_field_types``).
"""

import numbers
import typing
from dataclasses import fields

import yaml
from pydrake.common.yaml import yaml_load_data

MAX_FILE_BYTES = 1 << 20


def read_yaml_mapping(path, what, max_bytes=MAX_FILE_BYTES):
    """The text of a YAML file and its top-level mapping ({} for a file of nothing but comments).

    Args:
        path: the file. what: how to name it in errors ("scenario file", "hardware config").

    Raises:
        ValueError: "{what} {path}: ..." for a missing, binary, oversized or malformed file, YAML tags
            (refused by name; nothing is constructed from them), or a top level that is not a mapping.
    """
    text = read_text_file(path, what, max_bytes)
    try:
        for token in yaml.scan(text, Loader=yaml.SafeLoader):
            if isinstance(token, yaml.TagToken):
                raise ValueError(f"{what} {path}: YAML tags are not supported "
                                 f"({''.join(token.value)} at line {token.start_mark.line + 1})")
        check_unique_keys(text)
        document = yaml_load_data(text)
    except yaml.YAMLError as e:
        raise ValueError(f"{what} {path}: not valid YAML: {yaml_problem(e)}") from None
    if document is None:
        return text, {}
    if not isinstance(document, dict):
        raise ValueError(f"{what} {path}: its top level is a {type(document).__name__}, not a mapping of keys")
    return text, document


class _UniqueKeys(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (it would keep the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"the key '{key}' is given twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def check_unique_keys(text):
    """Raises yaml.YAMLError (naming the key and its line) if a mapping of ``text`` repeats a key."""
    yaml.load(text, Loader=_UniqueKeys)


def read_text_file(path, what, max_bytes=MAX_FILE_BYTES):
    """The text of a small file (UTF-8), or ValueError naming it: missing, binary, or too large (only
    ``max_bytes`` + 1 are ever read: ``/dev/zero`` is refused at once)."""
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as e:
        raise ValueError(f"{what} {path}: {e.strerror}") from None
    try:
        if b"\0" in raw:
            raise UnicodeDecodeError("utf-8", raw, 0, 1, "NUL byte")
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{what} {path}: not a text file") from None
    if len(raw) > max_bytes:
        raise ValueError(f"{what} {path}: larger than {max_bytes // 1024} KB")
    return text


def yaml_problem(error: yaml.YAMLError):
    """A YAML error in one line: the problem and where (line, column)."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    return problem if mark is None else f"{problem} (line {mark.line + 1}, column {mark.column + 1})"


def is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_field_types(record):
    """Each field of the dataclass ``record`` (a Scenario) holds its declared type: float, bool, str,
    int, dict[str, float], list[float] or Optional of one (from Python or a log's JSON, nothing has
    checked it yet); raises ValueError naming the first that does not."""
    for f in fields(record):
        value, kind = getattr(record, f.name), f.type
        if typing.get_origin(kind) is typing.Union:  # Optional[...]
            if value is None:
                continue
            kind = next(k for k in typing.get_args(kind) if k is not type(None))
        if kind is float:
            ok, wanted = is_number(value), "a number"
        elif kind is bool:
            ok, wanted = isinstance(value, bool), "true or false"
        elif kind is str:
            ok, wanted = isinstance(value, str), "a name"
        elif kind is int:
            ok, wanted = isinstance(value, numbers.Integral) and not isinstance(value, bool), "a whole number"
        elif typing.get_origin(kind) is dict:
            ok = isinstance(value, dict) and all(isinstance(k, str) and is_number(v) for k, v in value.items())
            wanted = "a mapping of names to numbers"
        else:  # list[float]
            ok, wanted = isinstance(value, (list, tuple)) and all(map(is_number, value)), "a list of numbers"
        if not ok:
            raise ValueError(f"{f.name} must be {wanted}, got {short_repr(value)}")


def short_repr(value, limit=40):
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."
