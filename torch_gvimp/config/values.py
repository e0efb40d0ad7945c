"""Value coercion for problem files and flags: text and YAML values to numbers, lists, flags.

These functions check the *type* of a value (a number, an integer, a list of numbers, finite) and
name where it came from in their message (``plan.yaml: start[1]: ...``, ``--epsilon: ...``).
Ranges and meanings are checked once, by the constructors (:mod:`torch_gvimp.checks`); the
settings layer (:mod:`torch_gvimp.config.settings`) re-labels those messages.
"""
from __future__ import annotations

import difflib
import math

import numpy as np
import torch

__all__ = ["fail", "number", "integer", "positive", "nonneg", "vector", "flag", "suggest", "check_keys",
           "check_finite_tree", "yaml_where", "device", "dtype", "fmt"]

#: the top-level keys of a problem file
TOP_KEYS = ("robot", "scene", "start", "goal", "request", "pair", "problem", "planner", "seeds", "seed", "threshold",
            "strategy", "dtype", "device")

#: called with a one-line note before slow steps (sphere fitting, large grids); the CLI sets it
note_hook = {"fn": None}


def note(text):
    if note_hook["fn"] is not None:
        note_hook["fn"](text)


def fail(label, text):
    raise ValueError(f"{label}: {text}" if label else text)


def number(v, label, what="a number"):
    if isinstance(v, bool) or v is None:
        fail(label, f"expected {what}, got {v!r}")
    if isinstance(v, str):
        try:
            v = float(v.strip())
        except ValueError:
            fail(label, f"expected {what}, got the text {v!r}")
    if not isinstance(v, (int, float, np.integer, np.floating)):
        fail(label, f"expected {what}, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        fail(label, f"is {v} (NaN or inf); give a finite number")
    return v


def integer(v, label, lo=None, hint=""):
    x = number(v, label, "an integer")
    if x != int(x):
        fail(label, f"must be an integer, got {v!r}{hint}")
    x = int(x)
    if lo is not None and x < lo:
        fail(label, f"must be an integer >= {lo}, got {x}{hint}")
    return x


def positive(v, label, hint=""):
    x = number(v, label)
    if x <= 0:
        fail(label, f"must be > 0, got {fmt(x)}{hint}")
    return x


def nonneg(v, label, hint=""):
    x = number(v, label)
    if x < 0:
        fail(label, f"must be >= 0, got {fmt(x)}{hint}")
    return x


def vector(v, label, length=None, what="numbers"):
    if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple, np.ndarray)):
        if isinstance(v, str) and "," in v:
            v = [t for t in v.strip().strip("[]").split(",") if t.strip()]
        else:
            fail(label, f"expected a list of {what} like [1.0, 2.0], got {v!r}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, (list, tuple, dict)):
            fail(label, f"expected a flat list of {what}, entry {i} is {x!r}")
        out.append(number(x, f"{label}[{i}]"))
    if length is not None and len(out) != length:
        fail(label, f"expected {length} {what}, got {len(out)}: {out}")
    return out


def fmt(x):
    return f"{x:g}" if isinstance(x, float) else repr(x)


def suggest(word, options):
    close = difflib.get_close_matches(str(word), list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_keys(mapping, known, label, what):
    for k in mapping:
        if k not in known:
            fail(label, f"unknown {what} {k!r}{suggest(k, known)}; known: {', '.join(known)}")


def flag(v, label):
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "yes", "on", "false", "no", "off"):
        return v.strip().lower() in ("true", "yes", "on")
    fail(label, f"expected true or false, got {v!r}")


def check_finite_tree(obj, label, root=True):
    """NaN or inf anywhere in a parsed YAML tree: ValueError naming the path (``file: a.b[2]``)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            check_finite_tree(v, f"{label}: {k}" if root else f"{label}.{k}", False)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            check_finite_tree(v, f"{label}[{i}]", False)
    elif isinstance(obj, float) and not math.isfinite(obj):
        fail(label, f"is {obj} (NaN or inf); every number in a problem file must be finite")
    elif isinstance(obj, str) and obj.strip().lower() in ("nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "-infinity"):
        fail(label, f"is {obj!r} (NaN or inf); every number in a problem file must be finite")


def yaml_where(err):
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return problem


def device(value, label):
    text = str(value).strip().lower()
    try:
        dev = torch.device(text)
    except (RuntimeError, ValueError):
        fail(label, f"unknown device {value!r}; use cpu or cuda (cuda:0, ...)")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            fail(label, f"device {text!r} asked for, but no CUDA GPU is available (torch.cuda.is_available() is False); "
                         "use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            fail(label, f"device {text!r} does not exist: {torch.cuda.device_count()} GPU(s) visible; use cuda:0")
    elif dev.type != "cpu":
        fail(label, f"device {text!r} is not supported; use cpu or cuda")
    return dev


def dtype(value, label):
    table = {"float32": torch.float32, "float64": torch.float64, "double": torch.float64, "single": torch.float32}
    text = str(value).strip().lower().replace("torch.", "")
    if text not in table:
        fail(label, f"unknown dtype {value!r}; use float32 or float64")
    return table[text]
