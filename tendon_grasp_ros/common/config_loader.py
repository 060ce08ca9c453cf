"""The one strict reader of every YAML file of the package, and its one error type.

Every configuration file (``study.yaml`` and the files it names, ``rig.yaml``, ``sim.yaml``,
``campaign.yaml``, the ROS params files) is read by :func:`load_yaml` and validated through
:class:`Section`, so the same rules hold everywhere:

- the file must be UTF-8 text and valid YAML; an empty file is an error;
- a key given twice in one mapping is an error (YAML would silently keep the last one),
  naming the key and both lines;
- ``1e12``, ``1.0e12`` and ``1.0e+12`` are all numbers (YAML 1.2), never strings;
- a key a section does not read is an error, with a did-you-mean and the known keys
  (:meth:`Section.done`);
- every number is finite and within the range the reader gives;
- a missing key is an error unless the reader gives a default.

Every error is a :class:`ConfigError` naming the file, the dotted key, what is wrong (with
the value) and what is expected (:mod:`tendon_grasp_ros.common.errors`, the package's one
exception family). This module imports nothing else of the package, so every layer
(theory, hardware, commands, nodes) can use it.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from tendon_grasp_ros.common.errors import ConfigError

__all__ = [
    "ConfigError",
    "NumberLoader",
    "Section",
    "StrictLoader",
    "load_yaml",
    "load_yaml_mapping",
    "range_text",
]

_MISSING = object()


# --------------------------------------------------------------------------- the loader


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that reads every usual float spelling as a number.

    YAML 1.1 (PyYAML) makes a float only of a dotted mantissa with a signed exponent
    (``1.0e+12``) and leaves ``1.0e12`` or ``1e12`` a *string*; here all three are floats,
    as in YAML 1.2 and in the ROS params parser, so a value is validated as the number it
    was meant to be. Duplicate keys are refused by :func:`load_yaml` on the composed nodes.
    """


#: The historical name of :class:`StrictLoader`.
NumberLoader = StrictLoader

#: Exponent forms YAML 1.1 misses: ``1e12``, ``1.0e12``, ``-2E-3``, ``.5e3``.
_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789.")
)

_MERGE_TAG = "tag:yaml.org,2002:merge"


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _check_duplicates(node: Node, path: str, file: str, seen: set[int]) -> None:
    """Refuse a key given twice in one mapping, anywhere under ``node``."""
    if id(node) in seen:  # an alias of a node already checked (or a recursive one)
        return
    seen.add(id(node))
    if isinstance(node, MappingNode):
        first: dict[tuple[str, str], int] = {}
        for key_node, value_node in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            if isinstance(key_node, ScalarNode):
                name = str(key_node.value)
                ident = (key_node.tag, name)
                line = key_node.start_mark.line + 1
                if ident in first:
                    raise ConfigError(
                        file,
                        _join(path, name),
                        f"is given twice, on lines {first[ident]} and {line} (YAML would "
                        "silently keep the last one)",
                        "each key once in a mapping: remove or rename one",
                    )
                first[ident] = line
            else:
                name = "<complex key>"
            _check_duplicates(value_node, _join(path, name), file, seen)
    elif isinstance(node, SequenceNode):
        for i, item in enumerate(node.value):
            _check_duplicates(item, f"{path}[{i}]", file, seen)


def _yaml_problem(err: yaml.YAMLError) -> str:
    """A one-line description of a YAML error with its line and column."""
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(f"{problem}{where}".split())


#: Bounds on what a configuration file may cost to read, checked before the work: its size,
#: the values it holds once every alias is expanded (a few aliases can stand for billions
#: of values), a scalar's length, and a number's (Python refuses ints past 4300 digits).
MAX_CONFIG_BYTES = 2**20
MAX_EXPANDED_VALUES = 100_000
MAX_SCALAR_CHARS = 4096
MAX_NUMBER_CHARS = 64
_NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")


def _check_cost(node: Node, file: str) -> None:
    """Refuse a document whose expanded size, scalars or numbers are beyond the bounds."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[Node, bool]] = [(node, False)]
    while stack:  # post-order, each distinct node once; an alias counts its subtree again
        n, done = stack.pop()
        kids = [c for kv in n.value for c in kv] if isinstance(n, MappingNode) else n.value
        if not done:
            if id(n) in sizes or id(n) in on_path:
                continue
            if isinstance(n, ScalarNode):
                text = str(n.value)
                number = n.tag in _NUMBER_TAGS
                if len(text) > (MAX_NUMBER_CHARS if number else MAX_SCALAR_CHARS):
                    what = "number" if number else "value"
                    raise ConfigError(
                        file,
                        f"<line {n.start_mark.line + 1}>",
                        f"holds a {what} of {len(text):,} characters",
                        f"at most {MAX_NUMBER_CHARS if number else MAX_SCALAR_CHARS}",
                    )
                sizes[id(n)] = 1
                continue
            if any(id(c) in on_path or c is n for c in kids):
                raise ConfigError(
                    file,
                    f"<line {n.start_mark.line + 1}>",
                    "holds itself through an alias (a value without end)",
                    "an alias of a value defined before it, not of one that contains it",
                )
            on_path.add(id(n))
            stack.append((n, True))
            stack.extend((c, False) for c in kids if id(c) not in sizes)
            continue
        on_path.discard(id(n))
        total = 1 + sum(sizes[id(c)] for c in kids)
        if total > MAX_EXPANDED_VALUES:
            raise ConfigError(
                file,
                "<file>",
                f"expands to more than {MAX_EXPANDED_VALUES:,} values through its aliases",
                "write the values out, or use fewer nested aliases",
            )
        sizes[id(n)] = total


def load_yaml(path: Path | str) -> Any:
    """Read ``path`` strictly (UTF-8, one YAML document, no duplicate key, YAML 1.2 numbers).

    Raises
    ------
    ConfigError
        If the file cannot be read, is not UTF-8, is empty, is not YAML or repeats a key.
    """
    path = Path(path)
    file = str(path)
    try:
        size = path.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(
                file,
                "<file>",
                f"is {size:,} bytes, more than a configuration file may be ({MAX_CONFIG_BYTES:,})",
                "the rig's YAML settings, not data",
            )
        raw = path.read_bytes()
    except OSError as err:
        why = err.strerror or str(err)
        raise ConfigError(
            file, "<file>", f"cannot read the file ({why})", "an existing, readable file"
        ) from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            file,
            "<file>",
            f"is not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start})",
            "a YAML text file saved as UTF-8",
        ) from None
    if not text.strip() or all(
        not line.strip() or line.lstrip().startswith("#") for line in text.splitlines()
    ):
        raise ConfigError(file, "<file>", "is empty", "a YAML mapping of keys to values")
    loader = None
    try:
        loader = StrictLoader(text)  # checks the characters: a NUL is refused here
        node = loader.get_single_node()
        if node is None:
            raise ConfigError(file, "<file>", "is empty", "a YAML mapping of keys to values")
        _check_cost(node, file)
        _check_duplicates(node, "", file, set())
        data = loader.construct_document(node)
        if data is None:
            raise ConfigError(file, "<file>", "holds no value", "a YAML mapping of keys to values")
        return data
    except yaml.YAMLError as err:
        raise ConfigError(
            file, "<file>", f"is not valid YAML: {_yaml_problem(err)}", "valid YAML syntax"
        ) from None
    except RecursionError:
        raise ConfigError(
            file, "<file>", "is nested too deeply", "a configuration mapping"
        ) from None
    finally:
        if loader is not None:
            loader.dispose()


def load_yaml_mapping(path: Path | str) -> dict[str, Any]:
    """:func:`load_yaml` of a file whose top level must be a mapping."""
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(
            str(path),
            "<top level>",
            f"is a {type(data).__name__}, not a mapping",
            "a mapping of keys to values",
        )
    return data


# --------------------------------------------------------------------------- ranges


def _num(x: float) -> str:
    """``8000000`` not ``8e+06``, ``0.0005`` not ``5e-04``; ``1e+12`` stays short."""
    if float(x).is_integer() and abs(x) < 1e10:
        return str(int(x))
    return f"{x:g}" if abs(x) >= 1e-4 or x == 0 else f"{x:.3g}"


def range_text(
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    exclusive_minimum: bool = False,
    exclusive_maximum: bool = False,
    unit: str = "",
) -> str:
    """``in (0, 2]``, ``>= 0 N``, ``<= 10 A`` or ``""``: the interval a value must lie in."""
    u = f" {unit}" if unit else ""
    if minimum is not None and maximum is not None:
        lo = "(" if exclusive_minimum else "["
        hi = ")" if exclusive_maximum else "]"
        return f"in {lo}{_num(minimum)}, {_num(maximum)}{hi}{u}"
    if minimum is not None:
        return f"{'>' if exclusive_minimum else '>='} {_num(minimum)}{u}"
    if maximum is not None:
        return f"{'<' if exclusive_maximum else '<='} {_num(maximum)}{u}"
    return f"({unit})" if unit else ""


def _in_range(
    value: float,
    minimum: float | None,
    maximum: float | None,
    exclusive_minimum: bool,
    exclusive_maximum: bool,
) -> bool:
    if minimum is not None and (value <= minimum if exclusive_minimum else value < minimum):
        return False
    above = maximum is not None and (value >= maximum if exclusive_maximum else value > maximum)
    return not above


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# --------------------------------------------------------------------------- sections


class Section:
    """A mapping read from ``file`` at the dotted ``prefix``, with typed, ranged getters.

    Every name a getter asks for is remembered; :meth:`done` then refuses every other key of
    the mapping (a typo, or a key of another version), naming the closest known one.
    """

    def __init__(self, data: Any, file: str, prefix: str = "") -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(
                file,
                prefix or "<top level>",
                f"is {_show(data)}, not a mapping",
                "a mapping of keys to values",
            )
        self.data = data
        self.file = str(file)
        self.prefix = prefix
        self.known: list[str] = []

    # -- bookkeeping ---------------------------------------------------------------------
    def key(self, name: Any) -> str:
        """The dotted path of ``name`` in this section."""
        return _join(self.prefix, str(name))

    def error(self, name: Any, problem: str, expected: str | None = None) -> ConfigError:
        """A :class:`ConfigError` for key ``name`` of this section."""
        return ConfigError(self.file, self.key(name), problem, expected)

    def allow(self, *names: Any) -> None:
        """Declare ``names`` as known keys without reading them."""
        for name in names:
            if name not in self.known:
                self.known.append(name)

    def has(self, name: Any) -> bool:
        """Whether ``name`` is given (it counts as known)."""
        self.allow(name)
        return name in self.data

    def done(self) -> None:
        """Refuse every key of the mapping that no getter read (nor :meth:`allow` named)."""
        known = [str(k) for k in self.known]
        for name in self.data:
            if name in self.known:
                continue
            close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.6)
            hint = f"did you mean '{close[0]}'? " if close else ""
            listed = ", ".join(known) if known else "none"
            raise self.error(
                name,
                f"is not a known key; {hint}known keys here: {listed}",
                "only the keys listed (check the spelling, or remove the key)",
            )

    def raw(self, name: Any, default: Any = _MISSING, expected: str = "a value") -> Any:
        """The value of ``name``; a missing key without a default is an error."""
        self.allow(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            others = [str(k) for k in self.data if k not in self.known]
            close = difflib.get_close_matches(str(name), others, n=1, cutoff=0.6)
            hint = f" (did you mean it by '{close[0]}'?)" if close else ""
            raise self.error(name, f"is missing{hint}", expected)
        return default

    # -- nested --------------------------------------------------------------------------
    def section(self, name: Any, default: Any = _MISSING) -> Section:
        """The nested mapping ``name``."""
        value = self.raw(name, default, "a mapping of keys to values")
        return Section(value, self.file, self.key(name))

    def sections(
        self, name: Any, *, min_items: int = 1, max_items: int | None = None
    ) -> list[Section]:
        """The list of mappings ``name`` as sections ``name[i]``."""
        if max_items is None:
            n = f"at least {min_items}"
        else:
            n = f"{min_items}" if max_items == min_items else f"{min_items} to {max_items}"
        what = f"a list of {n} mappings"
        value = self.raw(name, expected=what)
        if not isinstance(value, list):
            raise self.error(name, f"is {_show(value)}, not a list", what)
        if len(value) < min_items or (max_items is not None and len(value) > max_items):
            entries = "entry" if len(value) == 1 else "entries"
            raise self.error(name, f"has {len(value)} {entries}", what)
        return [Section(v, self.file, f"{self.key(name)}[{i}]") for i, v in enumerate(value)]

    # -- scalars -------------------------------------------------------------------------
    def number(
        self,
        name: Any,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
        exclusive_maximum: bool = False,
        unit: str = "",
    ) -> float:
        """A finite float within the range (``[minimum, maximum]``, ends optionally open)."""
        rng = range_text(
            minimum, maximum, exclusive_minimum=exclusive_minimum,
            exclusive_maximum=exclusive_maximum, unit=unit,
        )  # fmt: skip
        what = f"a finite number {rng}".rstrip()
        value = self.raw(name, default, what)
        return self.check_number(
            name, value, what, minimum, maximum, exclusive_minimum, exclusive_maximum
        )

    def check_number(
        self,
        name: Any,
        value: Any,
        what: str,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
        exclusive_maximum: bool = False,
    ) -> float:
        """``value`` (of key ``name``) as a finite float within the range, else an error."""
        if not _is_number(value):
            raise self.error(name, f"expected {what}, got {_show(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"expected {what}, got {value}")
        if not _in_range(value, minimum, maximum, exclusive_minimum, exclusive_maximum):
            raise self.error(name, f"expected {what}, got {value:g}")
        return value

    def integer(
        self,
        name: Any,
        default: Any = _MISSING,
        *,
        minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        """An integer within ``[minimum, maximum]``."""
        what = f"an integer {range_text(minimum, maximum)}".rstrip()
        value = self.raw(name, default, what)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected {what}, got {_show(value)}")
        if not _in_range(value, minimum, maximum, False, False):
            raise self.error(name, f"expected {what}, got {value}")
        return value

    def string(self, name: Any, default: Any = _MISSING, *, choices: Any = None) -> str:
        """A non-empty string, optionally one of ``choices``."""
        what = (
            f"one of {', '.join(sorted(choices))}" if choices is not None else "a non-empty string"
        )
        value = self.raw(name, default, what)
        if not isinstance(value, str) or not value:
            raise self.error(name, f"expected {what}, got {_show(value)}")
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, list(choices), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise self.error(name, f"expected {what}, got {value!r}{hint}")
        return value

    def text(self, name: Any, default: Any = _MISSING) -> str:
        """Free text (a description): any string, also empty."""
        value = self.raw(name, default, "a string")
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {_show(value)}")
        return value

    def boolean(self, name: Any, default: Any = _MISSING) -> bool:
        """A YAML boolean (true/false)."""
        value = self.raw(name, default, "true or false")
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {_show(value)}")
        return value

    # -- lists ---------------------------------------------------------------------------
    def vector(
        self,
        name: Any,
        length: int,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
        exclusive_maximum: bool = False,
        unit: str = "",
        what: str = "",
    ) -> tuple[float, ...]:
        """A list of ``length`` finite numbers, each within the range; keys ``name[i]``."""
        rng = range_text(
            minimum, maximum, exclusive_minimum=exclusive_minimum,
            exclusive_maximum=exclusive_maximum, unit=unit,
        )  # fmt: skip
        whole = f"a list of {length} numbers{' ' + what if what else ''}"
        if rng.startswith("("):  # a unit only
            whole += f" {rng}"
        elif rng:
            whole += f", each {rng}"
        value = self.raw(name, default, whole)
        if not isinstance(value, list) or len(value) != length:
            got = f"{len(value)} values" if isinstance(value, list) else _show(value)
            raise self.error(name, f"expected {whole}, got {got}")
        each = f"a finite number {rng}".rstrip()
        return tuple(
            self.check_number(
                f"{name}[{i}]", v, each, minimum, maximum, exclusive_minimum, exclusive_maximum
            )
            for i, v in enumerate(value)
        )

    def strings(
        self,
        name: Any,
        default: Any = _MISSING,
        *,
        length: int | None = None,
        choices: Iterable[str] | None = None,
        unique: bool = True,
    ) -> list[str]:
        """A non-empty list of non-empty strings (``length`` of them, if given)."""
        allowed = sorted(choices) if choices is not None else None
        what = f"a list of {length if length else 'one or more'} non-empty names"
        if unique:
            what += ", each once"
        value = self.raw(name, default, what)
        if (
            not isinstance(value, list)
            or not value
            or (length is not None and len(value) != length)
        ):
            raise self.error(name, f"expected {what}, got {_show(value)}")
        out = []
        for i, v in enumerate(value):
            if not isinstance(v, str) or not v:
                raise self.error(f"{name}[{i}]", f"expected a non-empty name, got {_show(v)}")
            if allowed is not None and v not in allowed:
                close = difflib.get_close_matches(v, allowed, n=1)
                hint = f"did you mean '{close[0]}'? " if close else ""
                raise self.error(
                    f"{name}[{i}]",
                    f"names {v!r}, which is not defined; {hint}expected one of "
                    + ", ".join(allowed),
                )
            if unique and v in out:
                raise self.error(f"{name}[{i}]", f"repeats {v!r}; expected each name once")
            out.append(v)
        return out
