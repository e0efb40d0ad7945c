"""Settings tables of problem files, derived from the constructors that take them.

A problem file's ``problem:`` settings are the keyword arguments of :class:`~torch_gvimp.Problem`,
its ``planner:`` settings those of :class:`~torch_gvimp.GVIPlanner` or :class:`~torch_gvimp.GPMP2`,
its ``strategy:`` fields those of :class:`~torch_gvimp.defaults.Strategy`, and a URDF robot's
options those of :class:`~torch_gvimp.URDFRobot`. Each table is read off the constructor's
signature (:func:`settings_of`): a new keyword argument with a default becomes a setting without
any change here. A value is converted to the type its annotation (or default) names
(:func:`coerce`: text from a flag becomes a number, ``none`` becomes None, ...); its range is
checked by the constructor itself, and :func:`relabel` re-says the constructor's
:class:`~torch_gvimp.checks.SettingError` with the place the value came from.
"""
from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import yaml

from ..checks import SettingError
from . import values as V

__all__ = ["Setting", "settings_of", "coerce", "relabel", "PROBLEM_PATH_SETTINGS", "problem_settings", "gvi_settings", "gpmp2_settings",
           "strategy_settings", "urdf_options"]


@dataclass(frozen=True)
class Setting:
    """One keyword argument: ``name``, its ``default`` and the ``kind`` its value is converted to
    ("int", "float", "bool", "str", "any"), ``optional`` when None is allowed."""

    name: str
    default: object
    kind: str
    optional: bool


def _kind(annotation, default) -> tuple[str, bool]:
    text = annotation if isinstance(annotation, str) else ("" if annotation is inspect.Parameter.empty
                                                          else getattr(annotation, "__name__", str(annotation)))
    parts = [p.strip() for p in text.split("|")] if text else []
    optional = "None" in parts or default is None
    parts = [p for p in parts if p != "None"]
    if len(parts) == 1 and parts[0] in ("int", "float", "bool", "str"):
        return parts[0], optional
    if not parts:
        for t in (bool, int, float, str):
            if isinstance(default, t):
                return t.__name__, optional
    return "any", optional


def settings_of(fn, skip=()) -> dict[str, Setting]:
    """The keyword arguments with defaults of ``fn`` (a function, or a class: its ``__init__``),
    minus ``skip``, as :class:`Setting` objects in signature order."""
    out = {}
    for p in inspect.signature(fn).parameters.values():
        if p.name in skip or p.default is inspect.Parameter.empty or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        kind, optional = _kind(p.annotation, p.default)
        out[p.name] = Setting(p.name, p.default, kind, optional)
    return out


_NONE = ("none", "null", "~")


def coerce(setting: Setting, value, label: str):
    """``value`` (from YAML, or text from a flag) converted to the setting's kind, with a message
    naming ``label`` when it cannot be; NaN and inf are refused for every kind."""
    if isinstance(value, str) and value.strip().lower() in _NONE and setting.optional:
        return None
    if value is None and setting.optional:
        return None
    k = setting.kind
    if k == "float":
        return V.number(value, label)
    if k == "int":
        return V.integer(value, label, None, f"; e.g. {setting.name}: {setting.default}")
    if k == "bool":
        return V.flag(value, label)
    if k == "str":
        if not isinstance(value, str):
            V.fail(label, f"expected text, got {value!r}")
        return value.strip()
    if isinstance(value, str):              # "any": text from a flag is read as YAML ([1, 2], 0.5, auto)
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError:
            pass
        if isinstance(value, str):
            try:
                value = float(value)           # YAML 1.1 reads 1e-3 as text
            except ValueError:
                return value.strip()
    V.check_finite_tree(value, label)
    if isinstance(value, float) and not math.isfinite(value):
        V.fail(label, f"is {value} (NaN or inf); give a finite number")
    return value


def relabel(err: SettingError, labels: dict, fallback: str):
    """Raise ``err`` again as a ValueError whose message names where the bad value came from
    (``labels[err.name]``, else ``fallback``)."""
    raise ValueError(err.render(labels.get(err.name, fallback))) from None


#: ``problem:`` settings that are file paths: a relative one is read from the folder of the file
#: that gives it (a flag's: the current folder), like the robot's ``config.robots.PATH_OPTIONS``
PROBLEM_PATH_SETTINGS = ("srdf",)


def problem_settings() -> dict[str, Setting]:
    """The ``problem:`` settings: :class:`~torch_gvimp.Problem`'s keyword arguments."""
    from ..problem import Problem
    return settings_of(Problem, skip=("extra_factors", "dtype", "device", "warn_collisions"))


def gvi_settings() -> dict[str, Setting]:
    """The ``planner:`` settings of ``type: gvi``: :class:`~torch_gvimp.GVIPlanner`'s fields."""
    from ..gvi import GVIPlanner
    return settings_of(GVIPlanner, skip=("callback", "progress"))


def gpmp2_settings() -> dict[str, Setting]:
    """The ``planner:`` settings of ``type: gpmp2``: :class:`~torch_gvimp.GPMP2`'s fields."""
    from ..gpmp2 import GPMP2
    return settings_of(GPMP2, skip=("callback", "progress"))


def strategy_settings() -> dict[str, Setting]:
    """The ``strategy:`` fields: :class:`~torch_gvimp.defaults.Strategy`'s, but ``seeds`` (the
    top-level ``seeds:`` key)."""
    from ..defaults import Strategy
    return settings_of(Strategy, skip=("seeds",))


def urdf_options() -> dict[str, Setting]:
    """The options of a URDF robot entry: :class:`~torch_gvimp.URDFRobot`'s keyword arguments."""
    from ..robots.urdf import URDFRobot
    return settings_of(URDFRobot, skip=("urdf_path",))
