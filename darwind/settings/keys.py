"""One setting: its name, type, range or choices, unit, default and meaning; one check; one
"did you mean".

A `Key` is how darwind declares every value a person can set: a CPG or ZMP parameter, a
command-socket param, a leaf of the calibration or of daemon.yaml (darwind.settings.tree), a
value of a simulator option. `Key.check` is the one set of rules a value must pass; a value it
refuses raises `Refused`, which says which rule the value broke, and each surface words that
for its readers (a file's line and key, a JSON-RPC error, a CLI option). `suggest` is the one
"did you mean" for a misspelt name.

Pure: no I/O, no YAML, no clock; darwind.cpg declares its parameters with it. `Key.check` runs
on the control loop's path (every Cpg.set), so it does the few comparisons a value needs and
nothing else.
"""

from __future__ import annotations

import difflib
import functools
import math
import sys
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

KINDS: tuple[type, ...] = (float, int, bool, str, list)
"""The types a key may have; ``list`` is a list of strings (e.g. telemetry field names)."""
MAX_LIST = 256   # the longest list a ``list`` key takes

# Why a value was refused (`Refused.reason`).
TYPE = "type"        # not of the key's type (a string for a number, 2.5 for an integer, ...)
FINITE = "finite"    # a number key given NaN or an infinity
RANGE = "range"      # a number outside min .. max
CHOICE = "choice"    # not one of the key's choices (for a list: `Refused.item` is not)
LENGTH = "length"    # a list longer than MAX_LIST

_BIG = sys.float_info.max   # the bound of an open side: every finite number is inside it


class Refused(ValueError):
    """A value a key does not take: the key, the value, the rule it broke (`reason`), and for a
    list the first item that is not a choice (`item`)."""

    def __init__(self, key: Key, value: Any, reason: str, item: Any = None) -> None:
        self.key, self.value, self.reason, self.item = key, value, reason, item
        super().__init__(f"{key.name or 'value'}: {value!r} is refused ({reason})")


@dataclass(frozen=True, slots=True)
class Key:
    """One setting. `min`/`max` bound a number (None: open on that side); `choices` lists the
    values a key takes (a list key: the items); `default` is the value when none is given (None:
    no default, the value comes from a file or the caller); `required`: a caller must give it
    (a socket method's param)."""

    name: str
    type: type = float
    min: float | None = None
    max: float | None = None
    unit: str = ""
    default: Any = None
    doc: str = ""
    choices: Sequence[Any] | None = None   # any sequence given; kept as a tuple
    required: bool = False
    _lo: float = field(init=False, repr=False, compare=False)
    _hi: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        where = f"key {self.name or '(unnamed)'}"
        if self.type not in KINDS:
            raise ValueError(f"{where}: type must be one of "
                             f"{', '.join(t.__name__ for t in KINDS)}, not {self.type!r}")
        numeric = self.type in (float, int)
        if not numeric and (self.min is not None or self.max is not None):
            raise ValueError(f"{where}: min and max bound numbers, not {self.type.__name__}")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"{where}: min {self.min} > max {self.max}")
        if self.choices is not None:
            choices = tuple(self.choices)
            item = str if self.type is list else self.type
            wrong = [c for c in choices if not _is(item, c)]
            if wrong or not choices:
                raise ValueError(f"{where}: choices must be {item.__name__} values, not "
                                 f"{wrong[0]!r}" if wrong else f"{where}: choices are empty")
            object.__setattr__(self, "choices", choices)
        object.__setattr__(self, "_lo", -_BIG if self.min is None else self.min)
        object.__setattr__(self, "_hi", _BIG if self.max is None else self.max)
        if self.default is not None:
            try:
                self.check(self.default)
            except Refused:
                raise ValueError(f"{where}: its default {self.default!r} is refused by its own "
                                 f"rules") from None

    def check(self, value: Any) -> Any:
        """The value as this key's type (an int for a float key becomes a float; a list loses
        its repeats, keeping order), or raise Refused."""
        kind = self.type
        if kind is float:
            if value.__class__ is bool or not isinstance(value, (float, int)):
                raise Refused(self, value, TYPE)
            number = float(value)
            if not self._lo <= number <= self._hi:   # also refuses NaN and the infinities
                raise Refused(self, value, RANGE if math.isfinite(number) else FINITE)
            if self.choices is not None and number not in self.choices:
                raise Refused(self, value, CHOICE)
            return number
        if kind is int:
            if value.__class__ is bool or not isinstance(value, int):
                if isinstance(value, float) and not math.isfinite(value):
                    raise Refused(self, value, FINITE)
                raise Refused(self, value, TYPE)
            if not self._lo <= value <= self._hi:
                raise Refused(self, value, RANGE)
            if self.choices is not None and value not in self.choices:
                raise Refused(self, value, CHOICE)
            return int(value)
        if kind is bool:
            if value is True or value is False:
                return value
            raise Refused(self, value, TYPE)
        if kind is str:
            if not isinstance(value, str):
                raise Refused(self, value, TYPE)
            if self.choices is not None and value not in self.choices:
                raise Refused(self, value, CHOICE)
            return value
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise Refused(self, value, TYPE)
        if len(value) > MAX_LIST:
            raise Refused(self, value, LENGTH)
        if self.choices is not None:
            unknown = next((v for v in value if v not in self.choices), None)
            if unknown is not None:
                raise Refused(self, value, CHOICE, unknown)
        return list(dict.fromkeys(value))


def _is(kind: type, value: Any) -> bool:
    """Whether `value` is of `kind` as a key sees it (a bool is not a number, an int is a float)."""
    if kind is bool:
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False
    return isinstance(value, (int, float)) if kind is float else isinstance(value, kind)


def suggest(word: str, candidates: Iterable[str], n: int = 1) -> tuple[str, ...]:
    """The candidates closest to `word`, best first, at most `n` (difflib's ratio >= 0.6): what
    a "did you mean" offers for a misspelt name.

    A word more than 7/3 times as long as every candidate cannot reach the 0.6 ratio, so it is
    not compared at all, nor remembered: a 60 kB method name sent to the socket would take
    milliseconds to compare, and a cache of such keys would hold megabytes.
    """
    options = tuple(candidates)
    if len(word) * 3 > 7 * max(map(len, options), default=0):
        return ()
    return _closest(word, options, n)


@functools.lru_cache(maxsize=1024)
def _closest(word: str, candidates: tuple[str, ...], n: int) -> tuple[str, ...]:
    """difflib's closest matches, remembered: each comparison is ~0.1 ms of the caller's thread
    (the socket server's), and a client repeating a misspelt batch should not cost that again
    and again."""
    return tuple(difflib.get_close_matches(word, candidates, n=n))
