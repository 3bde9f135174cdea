"""Strict readers for parameters given as text or loosely typed values (Mitsuba properties,
XML attributes, command-line values): a boolean is a boolean or the word true/false, never
the truthiness of a string (bool("false") is True)."""
from __future__ import annotations

_TRUE, _FALSE = "true", "false"


def parse_bool(value, name: str, where: str = "integrator parameter") -> bool:
    """A Mitsuba <boolean> (a Python bool) or the string 'true'/'false' (any case, spaces
    around allowed); anything else raises ValueError naming the parameter."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str):
        word = value.strip().lower()
        if word == _TRUE:
            return True
        if word == _FALSE:
            return False
    raise ValueError(f"{where} {name}={value!r}: expected a boolean (<boolean name=\"{name}\" value=\"true\"/> "
                     f"or the string true/false)")


def check_flag(value, name: str) -> bool:
    """A flag of the Python API: True/False (NumPy bools too); anything else, the strings
    "no" and "false" or the integers 0 and 1 included, raises TypeError naming the argument."""
    if isinstance(value, bool):
        return value
    import numpy as np

    if isinstance(value, np.bool_) or (isinstance(value, np.ndarray) and value.shape == () and
                                        value.dtype == np.bool_):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")


def get_bool(props, name: str, default: bool, where: str = "integrator parameter") -> bool:
    """A boolean Mitsuba property read strictly (see parse_bool); default when absent."""
    if name not in props:
        return default
    return parse_bool(props.get(name), name, where)


def check_int_range(value, name: str, lo: int, hi: int) -> int:
    """An integer in [lo, hi] (a float only if it is a whole number), else ValueError naming it."""
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    try:
        as_int = int(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if isinstance(value, float) and as_int != value:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if not lo <= as_int <= hi:
        raise ValueError(f"{name} must be between {lo} and {hi}, got {value!r}")
    return as_int
