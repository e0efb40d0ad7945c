"""Argument checks of the constructors, written once.

Every constructor that takes a setting (``Problem``, ``GVIPlanner``, ``GPMP2``, ``Strategy``,
robots) checks it with these functions. A failed check raises :class:`SettingError`, a
``ValueError`` that remembers which argument was wrong, what is wrong and how to fix it, so that
the problem-file layer (:mod:`torch_gvimp.config`) can re-say the same message with the place the
value came from (``plan.yaml: problem.n_states: must be ...``, ``--n-states: must be ...``)
instead of keeping a copy of the check.

This module imports nothing from the package (it sits below every layer).
"""
from __future__ import annotations

import math

__all__ = ["SettingError", "positive", "nonnegative", "integer", "unit_step", "choice", "optional_positive",
           "finite_number", "MAX_ITERATIONS"]


#: most iterations a planner takes (more is not what this planner is meant for)
MAX_ITERATIONS = 1_000_000


class SettingError(ValueError):
    """A bad constructor argument.

    Attributes:
        name: the argument's name (``n_states``).
        problem: what is wrong, phrased after the name (``must be an integer >= 3, got 2``).
        fix: how to fix it (may be empty).
        example: a good value (rendered ``name=value`` in Python, ``name: value`` in a file).
    """

    def __init__(self, name: str, problem: str, fix: str = "", example=None):
        self.name, self.problem, self.fix, self.example = name, problem, fix, example
        super().__init__(self.render(None))

    def render(self, label: str | None) -> str:
        """The message; with ``label`` (where the value came from) in the file form
        ``label: problem; fix, e.g. name: value``, else ``name problem; fix, e.g. name=value``."""
        eg = "" if self.example is None else (f"e.g. {self.name}: {self.example}" if label else
                                              f"e.g. {self.name}={self.example}")
        tail = "; ".join(t for t in (self.fix, eg) if t) if not (self.fix and eg) else f"{self.fix}, {eg}"
        head = f"{label}: {self.problem}" if label else f"{self.name} {self.problem}"
        return f"{head}; {tail}" if tail else head


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if hasattr(v, "shape") and getattr(v, "ndim", 1) == 0:
        return f"{float(v):g}"
    return repr(v)


def finite_number(name: str, value, fix: str = "", example=None):
    """value as given when it is a finite real number (or tensor of them); else SettingError."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        raise SettingError(name, f"must be a number, got {value!r}", fix, example)
    try:
        import torch
        t = torch.as_tensor(value).detach()
    except (TypeError, ValueError, RuntimeError):
        raise SettingError(name, f"must be a number, got {value!r}", fix, example) from None
    if t.is_complex() or t.dtype == torch.bool or not bool(torch.isfinite(t).all()):
        raise SettingError(name, f"must be finite, got {_fmt(value)} (NaN or inf)",
                           fix, example)
    return value


def _min(value):
    import torch
    return float(torch.as_tensor(value).detach().min())


def positive(name: str, value, fix: str = "", example=None):
    """A finite number > 0 (or a tensor of them)."""
    finite_number(name, value, fix, example)
    if _min(value) <= 0:
        raise SettingError(name, f"must be > 0, got {_fmt(value)}",
                           fix, example)
    return value


def optional_positive(name: str, value, fix: str = "", example=None):
    """None, or a finite number > 0."""
    return None if value is None else positive(name, value, fix, example)


def nonnegative(name: str, value, fix: str = "", example=None):
    """A finite number >= 0 (or a tensor of them)."""
    finite_number(name, value, fix, example)
    if _min(value) < 0:
        raise SettingError(name, f"must be >= 0, got {_fmt(value)}",
                           fix, example)
    return value


def integer(name: str, value, lo: int | None = None, hi: int | None = None, fix: str = "", example=None):
    """A Python int (not a bool) in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int):
        what = f"an integer >= {lo}" if lo is not None else "an integer"
        raise SettingError(name, f"must be {what}, got {value!r}", fix, example)
    if lo is not None and value < lo:
        raise SettingError(name, f"must be an integer >= {lo}, got {value}", fix, example)
    if hi is not None and value > hi:
        raise SettingError(name, f"must be at most {hi:,}, got {value:,}; that is more than this planner is meant for",
                           "", None)
    return value


def unit_step(name: str, value, fix: str = "", example=None):
    """A number in (0, 1]."""
    finite_number(name, value, fix, example)
    if not 0 < float(value) <= 1:
        raise SettingError(name, f"must be in (0, 1], got {_fmt(value)}", fix, example)
    return value


def unit_interval(name: str, value, fix: str = "", example=None):
    """A number in [0, 1]."""
    finite_number(name, value, fix, example)
    if not 0 <= float(value) <= 1:
        raise SettingError(name, f"must be in [0, 1], got {_fmt(value)}", fix, example)
    return value


def choice(name: str, value, options, fix: str = ""):
    """One of ``options``."""
    if value not in options:
        raise SettingError(name, f"must be {' or '.join(repr(o) for o in options)}, got {value!r}", fix)
    return value
