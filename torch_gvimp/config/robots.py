"""Robot entries of problem files: a shipped name, a URDF path or a mapping → a robot.

A URDF robot's options are :class:`~torch_gvimp.URDFRobot`'s keyword arguments
(:func:`torch_gvimp.config.settings.urdf_options`), so a new constructor option is a new entry
option with no change here.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..checks import SettingError
from . import values as V
from .settings import coerce, urdf_options

__all__ = ["robot_spec", "build_robot", "robot_label", "resolve", "looks_like_path", "PATH_OPTIONS"]

#: options that name files (resolved against the folder of the file that names them)
PATH_OPTIONS = ("spheres", "mesh_dir", "srdf")


def resolve(path, base_dir):
    p = Path(os.path.expanduser(str(path)))
    return str((Path(base_dir) / p).resolve() if not p.is_absolute() else p.resolve())


def looks_like_path(text: str) -> bool:
    return os.sep in text or "/" in text or Path(text).suffix != ""


def robot_spec(value, base_dir, label) -> dict:
    """Normalise a robot entry (name, URDF path or mapping) to ``{"name": ...}`` or ``{"urdf": abs}``
    plus options; relative paths are taken from base_dir."""
    from ..robots import available
    known = list(available())
    if isinstance(value, str):
        text = value.strip()
        if text in known:
            return {"name": text}
        if text.lower().endswith((".urdf", ".xml")) or looks_like_path(text) or os.path.exists(os.path.join(base_dir, text)):
            return {"urdf": resolve(text, base_dir)}
        V.fail(label, f"unknown robot {text!r}{V.suggest(text, known)}; known robots: {', '.join(known)}; "
                     "or give the path to a URDF file (e.g. robot: arm.urdf)")
    if not isinstance(value, dict):
        V.fail(label, f"expected a robot name, a URDF path or a mapping (name: ... or urdf: ...), got {value!r}")
    spec = dict(value)
    if ("name" in spec) == ("urdf" in spec):
        V.fail(label, "a robot mapping needs exactly one of name: (a shipped robot) or urdf: (a URDF file)")
    if "name" in spec:
        name = spec["name"]
        if name not in known:
            V.fail(f"{label}.name", f"unknown robot {name!r}{V.suggest(name, known)}; known robots: {', '.join(known)}")
        for k in PATH_OPTIONS:
            if isinstance(spec.get(k), str):
                spec[k] = resolve(spec[k], base_dir)
        return spec
    if not isinstance(spec["urdf"], str):
        V.fail(f"{label}.urdf", f"expected the path of a URDF file, got {spec['urdf']!r}")
    V.check_keys({k: v for k, v in spec.items() if k != "urdf"}, list(urdf_options()), label, "URDF robot option")
    spec["urdf"] = resolve(spec["urdf"], base_dir)
    for k in PATH_OPTIONS:
        if isinstance(spec.get(k), str):
            spec[k] = resolve(spec[k], base_dir)
    return spec


def build_robot(spec: dict, label: str = "robot", option_labels: dict | None = None):
    """A robot from a normalised robot spec (see :func:`robot_spec`); ``option_labels`` names
    where each option came from (e.g. ``{"radius": "--radius"}``) in messages."""
    from ..robots import URDFRobot, load as load_robot
    kw = {k: v for k, v in spec.items() if k not in ("name", "urdf")}
    if "name" in spec:
        try:
            return load_robot(spec["name"], **kw)
        except TypeError as err:
            V.fail(label, f"robot {spec['name']!r} does not take the option(s) {', '.join(kw)} ({err}); "
                         "remove them (point robots take radius; shipped arms take URDF options such as spheres)")
        except FileNotFoundError as err:
            raise FileNotFoundError(f"{label}: {err}") from None
        except SettingError as err:
            raise ValueError(err.render((option_labels or {}).get(err.name, f"{label}.{err.name}"))) from None
        except ValueError as err:
            V.fail(label, str(err))
    path = spec["urdf"]
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{label}: URDF file not found: {path}; check the path (relative paths are read "
                                "from the problem file's folder, or from the current folder for --robot)")
    if isinstance(kw.get("spheres"), str) and not os.path.isfile(kw["spheres"]):
        raise FileNotFoundError(f"{label}.spheres: sphere file not found: {kw['spheres']}; check the path, or leave "
                                "spheres out to fit them from the URDF's collision geometry")
    options = urdf_options()
    kw = {k: coerce(options[k], v, f"{label}.{k}") if k in options and not isinstance(v, dict) else v
          for k, v in kw.items()}
    if kw.get("spheres") is None:
        V.note(f"fitting collision spheres to the collision geometry of {Path(path).name} (seconds per link; "
              "`torch-gvimp spheres` saves them once, for robot: {urdf: ..., spheres: ...})")
    try:
        return URDFRobot(path, **kw)
    except FileNotFoundError as err:
        raise FileNotFoundError(f"{label}: {err}; fix the path in the URDF or pass mesh_dir") from None
    except TypeError as err:
        V.fail(label, f"bad URDF robot option ({err}); known options: {', '.join(urdf_options())}")
    except ValueError as err:
        V.fail(label, f"{err}; fix the URDF (or its sphere file) or give a valid one")
    except Exception as err:  # parsers of third-party libraries raise anything
        V.fail(label, f"could not load the URDF {path}: {type(err).__name__}: {err}; fix the file or point robot: at a valid URDF")


def robot_label(spec):
    return spec["name"] if "name" in spec else Path(spec["urdf"]).name
