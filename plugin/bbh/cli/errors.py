"""How the `bbh` command reports errors: one line `bbh <cmd>: error: <message>` and exit status 2
for ordinary user errors (bad arguments, files, scenes, sizes); the full traceback only with
`--debug` or BBH_DEBUG=1. Messages wrapped by Mitsuba (its RuntimeError around an error raised
by one of our integrators, a Python traceback inside) are reduced to the innermost message."""
from __future__ import annotations

import os
import re
import sys

DEBUG_ENV = "BBH_DEBUG"
USER_ERROR = 2
INTERNAL_ERROR = 1

# Exceptions that an ordinary mistake produces (after the commands' own checks): bad values,
# missing or unwritable files, Mitsuba's loader and plugin errors, a variant this machine lacks.
_USER_ERRORS = (ValueError, OSError, RuntimeError, ImportError, IndexError, KeyError, TypeError, OverflowError,
                UnicodeDecodeError, MemoryError)


_DEBUG_ON, _DEBUG_OFF = ("1", "true", "yes", "on"), ("", "0", "false", "no", "off")


def debug_env_problem() -> str | None:
    """What is wrong with $BBH_DEBUG (None when it is unset or a clear on/off word)."""
    value = os.environ.get(DEBUG_ENV, "")
    if value.strip().lower() in _DEBUG_ON + _DEBUG_OFF:
        return None
    return f"{DEBUG_ENV}={value!r}: expected 1/true/yes/on or 0/false/no/off"


def debug_enabled(args=None) -> bool:
    """--debug, or $BBH_DEBUG set to an 'on' word (an unclear value counts as off here; main()
    refuses it before the command runs)."""
    return bool(getattr(args, "debug", False)) or os.environ.get(DEBUG_ENV, "").strip().lower() in _DEBUG_ON


_PY_ERROR_LINE = re.compile(r"^\s*(?:\w+\.)*(\w*(?:Error|Exception)): (.+)$")


def _strip_locations(line: str) -> str:
    """Drops Mitsuba's source-location prefixes such as '[parser.cpp:1718] '."""
    return re.sub(r"^\s*(\[[\w./-]+(:\d+)?\]\s*)+", "", line).strip()


def _mitsuba_core_message(text: str) -> str:
    """The meaningful part of a Mitsuba error. When it embeds a Python traceback (an error raised
    in one of our integrators while Mitsuba built the scene), the context before the traceback
    (which file, line and plugin) joined with the innermost exception's message; otherwise its
    lines with the source-location prefixes dropped."""
    lines = [l for l in text.splitlines() if l.strip()]
    if not lines:
        return text.strip()
    marker = "Traceback (most recent call last)"
    head = _strip_locations(lines[0].split(marker)[0]).rstrip(": ")
    py = [m for m in (_PY_ERROR_LINE.match(l) for l in lines[1:]) if m]
    if marker in text and py:
        inner = _strip_locations(py[-1].group(2))
        return f"{head}: {inner}" if head else inner
    cleaned = [_strip_locations(l) for l in lines]
    cleaned = [l for l in cleaned if l and not l.startswith(("File ", "^"))]
    return " ".join(cleaned[:3]) if len(cleaned) <= 3 else cleaned[0] + " ... " + cleaned[-1]


# Dr.Jit's wrapper around an error raised inside mi.render ("... (see above)", with nothing
# above it): the message is the wrapped error's, chained as __cause__.
_DRJIT_WRAPPER = "error while performing a custom differentiable operation"


def interrupted(exc: BaseException) -> bool:
    """Ctrl-C, also when Mitsuba or Dr.Jit re-raised it wrapped in their own error."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def describe(exc: BaseException) -> str:
    """One line for the user."""
    while _DRJIT_WRAPPER in str(exc) and (exc.__cause__ or exc.__context__) is not None:
        exc = exc.__cause__ or exc.__context__
    if isinstance(exc, FileNotFoundError) and exc.filename and not exc.args[1:]:
        msg = str(exc)
    elif isinstance(exc, OSError) and exc.filename:
        msg = f"{exc.filename}: {exc.strerror or exc}"
    elif isinstance(exc, RuntimeError):
        msg = _mitsuba_core_message(str(exc))
    elif isinstance(exc, KeyError):
        msg = f"missing {exc}"
    else:
        msg = str(exc) or type(exc).__name__
    if isinstance(exc, TypeError) and "incompatible function arguments" in msg:
        # nanobind's dump of every overload's signature: the first line says what was called.
        msg = msg.splitlines()[0] + " (a value out of the range or of the type the C++ core takes)"
    msg = " ".join(msg.split())  # one line
    if isinstance(exc, MemoryError):
        msg = "out of memory" + (f": {msg}" if msg != "MemoryError" else "")
    return msg


def report(command: str, exc: BaseException, stream=None) -> int:
    """Prints the one-line error and returns the exit status."""
    stream = stream or sys.stderr
    while _DRJIT_WRAPPER in str(exc) and (exc.__cause__ or exc.__context__) is not None:
        exc = exc.__cause__ or exc.__context__  # classified by the wrapped error
    if isinstance(exc, _USER_ERRORS):
        print(f"bbh {command}: error: {describe(exc)}", file=stream)
        return USER_ERROR
    print(f"bbh {command}: internal error: {type(exc).__name__}: {describe(exc)} "
          f"(run with --debug or {DEBUG_ENV}=1 for the traceback)", file=stream)
    return INTERNAL_ERROR
