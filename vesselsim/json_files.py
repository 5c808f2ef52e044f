"""JSON as the project writes and reads it: strict on the way out, bounded on the way in.

Every summary, gains file, study description and member record goes through `dumps`, so
what the project writes is strict JSON (RFC 8259) that any tool opens: NumPy scalars and
arrays become plain numbers and lists, and a NaN or an infinity, which JSON has no word
for, becomes `null` (a statistic that has no value says why in a note beside it, not
with a bare NaN). Every JSON file a user gives goes through `read_json`, which refuses a
file too large or nested too deep to be a document of this project before Python's
parser meets it (a deeply nested file would otherwise end in a `RecursionError`).

This module imports no model code.
"""

from __future__ import annotations

import json
import math
import os
import re

from .user_input import input_file

#: The largest JSON file a user may give [bytes]: a gains file is about 2 kB, a study
#: description of the largest grid about 1 MB.
MAX_BYTES = 16 * 2**20
#: The deepest nesting of objects and arrays a user's JSON may have: the project's own
#: documents are at most 4 deep.
MAX_DEPTH = 32


def plain(value):
    """`value` as plain JSON types: dicts (keys as strings), lists, str, bool, int, float
    or None; NumPy scalars and arrays converted, tuples as lists, and a non-finite float
    (NaN, ±inf) as None."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # NumPy (and JAX) arrays, scalars
        return plain(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value, indent: int | None = 2) -> str:
    """Strict JSON text of `value` (`plain`), ending in a newline when indented.
    TypeError for a value JSON cannot hold (an object, a set)."""
    text = json.dumps(plain(value), indent=indent, allow_nan=False)
    return text + "\n" if indent is not None else text


#: A JSON string, its escapes included, and what is not a bracket: `_too_deep` drops both
#: at C speed and walks the brackets left.
_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")


def _too_deep(text: str, max_depth: int) -> bool:
    """Whether JSON `text` nests objects and arrays deeper than `max_depth` (brackets in
    strings do not count). Milliseconds for a document of numbers; a 16 MiB file of
    nothing but brackets takes a second or two."""
    if text.count("[") + text.count("{") <= max_depth:
        return False
    depth = 0
    for bracket in _NOT_BRACKET.sub("", _STRING.sub("", text)):
        depth += 1 if bracket in "[{" else -1
        if depth > max_depth:
            return True
    return False


def read_json(name: str, path, *, max_bytes: int = MAX_BYTES, max_depth: int = MAX_DEPTH):
    """The JSON document of the file `path`, which the user gave as `name` (an option such
    as "--gains"). ValueError naming `name` and the path where the file is larger than
    `max_bytes`, is not UTF-8, nests deeper than `max_depth` or is not JSON (NaN and
    Infinity are not JSON either), and where it is missing, a folder or unreadable."""
    # A missing file, a folder or an unreadable file is refused by name, not as an OSError.
    path = input_file(name, path)
    size = os.path.getsize(path)
    if size > max_bytes:
        raise ValueError(
            f"{name} {str(path)!r} is {size / 2**20:.1f} MiB; a JSON file of this project is "
            f"at most {max_bytes / 2**20:g} MiB"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{name} {str(path)!r} is not JSON (not UTF-8 text)") from None
    if _too_deep(text, max_depth):
        raise ValueError(
            f"{name} {str(path)!r} nests more than {max_depth} levels deep; a JSON file of "
            f"this project nests at most {max_depth}"
        )

    def refuse_constant(word):
        raise ValueError(f"{name} {str(path)!r} is not JSON: {word} is not a JSON value")

    try:
        return json.loads(text, parse_constant=refuse_constant)
    except json.JSONDecodeError as err:
        raise ValueError(f"{name} {str(path)!r} is not JSON: {err}") from None
