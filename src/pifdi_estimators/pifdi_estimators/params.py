"""Read ROS 2 parameter files without ROS, so the core and the nodes share one source.

A ROS 2 params file maps node names (or the wildcard ``/**``) to a ``ros__parameters``
dictionary. Nested dictionaries become dotted parameter names, exactly as rclpy does
(``airframe: {mass_kg: 2.0}`` -> ``airframe.mass_kg``).

:func:`load_params` merges the wildcard section and then the node's own section of each
file, in order, so later files override earlier ones.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml


class ParameterError(ValueError):
    """A parameter is missing or has an invalid value. The message names it."""

    def __init__(self, name: str, reason: str):
        self.name = name
        self.reason = reason
        super().__init__(f"parameter '{name}': {reason}")

    def __reduce__(self):
        # picklable with its two arguments: a Monte Carlo worker process can send it back
        return type(self), (self.name, self.reason)


def config_dir() -> Path:
    """Directory of pifdi_estimators' own config files (airframe.yaml, fdi.yaml,
    geometries.yaml, presets/).

    Order: ``$PIFDI_CONFIG_DIR``; the package's source folder ``<package>/config`` (a
    source tree, an editable or a colcon ``--symlink-install``: the module file, resolved,
    lies in the source folder); ``share/pifdi_estimators/config`` of the install prefix
    (found through the ament index, else under ``sys.prefix``: colcon isolated or merged
    install, pip install).
    """
    env = os.environ.get("PIFDI_CONFIG_DIR")
    if env:
        return Path(env)
    return _package_config_dir("pifdi_estimators", Path(__file__), "airframe.yaml")


def _package_config_dir(package: str, module_file: Path, marker: str) -> Path:
    # config/ of `package`: in its source folder (module_file is <folder>/<package>/x.py),
    # else in its share directory; `marker` is a file that config/ holds
    import sys

    folder = Path(module_file).resolve().parents[1]
    cand = folder / "config"
    if (folder / "package.xml").is_file() and (cand / marker).is_file():
        return cand
    tried = [str(cand)]
    try:
        from ament_index_python.packages import get_package_share_directory

        cand = Path(get_package_share_directory(package)) / "config"
        if (cand / marker).is_file():
            return cand
        tried.append(str(cand))
    except Exception:  # no ament index, or the package is not in it
        tried.append(f"share/{package}/config of every AMENT_PREFIX_PATH entry")
    cand = Path(sys.prefix) / "share" / package / "config"
    if (cand / marker).is_file():
        return cand
    tried.append(str(cand))
    raise FileNotFoundError(
        f"cannot find the config directory of {package} (no {marker} in: {', '.join(tried)}); "
        "install the package (colcon build, pip install) or set PIFDI_CONFIG_DIR")


def _flatten(prefix: str, value: Any, out: dict) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value


def read_params_file(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Return ``{section: {dotted.name: value}}`` for a ROS 2 params file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"params file not found: {path}") from None
    except yaml.YAMLError as exc:
        raise ParameterError(str(path), f"not valid YAML: {exc}") from None
    if not isinstance(data, Mapping):
        raise ParameterError(str(path), "a params file must map node names to 'ros__parameters'")
    sections: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        if not isinstance(body, Mapping) or "ros__parameters" not in body:
            raise ParameterError(f"{path}:{node}", "section has no 'ros__parameters' key")
        flat: dict[str, Any] = {}
        _flatten("", body["ros__parameters"] or {}, flat)
        sections[str(node)] = flat
    return sections


def _node_keys(node_name: str) -> list[str]:
    name = node_name.lstrip("/")
    return [name, "/" + name]


def load_params(paths: Iterable[str | os.PathLike], node_name: str | None = None) -> dict[str, Any]:
    """Merge the ``/**`` and ``node_name`` sections of each file (later files win)."""
    merged: dict[str, Any] = {}
    for p in paths:
        sections = read_params_file(p)
        for key in ("/**", "**"):
            merged.update(sections.get(key, {}))
        if node_name:
            for key in _node_keys(node_name):
                merged.update(sections.get(key, {}))
    return merged


def default_param_files() -> list[Path]:
    """pifdi_estimators' own params files, in override order: airframe.yaml, fdi.yaml.

    (The simulator's list, with its sim.yaml between them, is
    ``pifdi_sim.config_paths.default_param_files()``.)"""
    d = config_dir()
    return [d / "airframe.yaml", d / "fdi.yaml"]


# ---------------------------------------------------------------- value checks
def require(params: Mapping[str, Any], name: str) -> Any:
    if name not in params:
        raise ParameterError(name, "missing")
    return params[name]


def get_float(params: Mapping[str, Any], name: str, default: float | None = None, *,
              min_value: float | None = None, max_value: float | None = None,
              strictly_positive: bool = False) -> float:
    """A finite float parameter, range-checked; raises :class:`ParameterError`."""
    value = params.get(name, default)
    if value is None:
        raise ParameterError(name, "missing")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, f"expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(name, f"must be finite, got {value}")
    if strictly_positive and value <= 0.0:
        raise ParameterError(name, f"must be > 0, got {value}")
    if min_value is not None and value < min_value:
        raise ParameterError(name, f"must be >= {min_value}, got {value}")
    if max_value is not None and value > max_value:
        raise ParameterError(name, f"must be <= {max_value}, got {value}")
    return value


def get_int(params: Mapping[str, Any], name: str, default: int | None = None, *,
            min_value: int | None = None) -> int:
    value = params.get(name, default)
    if value is None:
        raise ParameterError(name, "missing")
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(name, f"expected an integer, got {value!r}")
    if min_value is not None and value < min_value:
        raise ParameterError(name, f"must be >= {min_value}, got {value}")
    return int(value)


def get_choice(params: Mapping[str, Any], name: str, choices: Iterable[str],
               default: str | None = None) -> str:
    value = params.get(name, default)
    choices = list(choices)
    if value not in choices:
        raise ParameterError(name, f"must be one of {choices}, got {value!r}")
    return str(value)


def get_vector(params: Mapping[str, Any], name: str, length: int,
               default: Iterable[float] | None = None, *, nonnegative: bool = False):
    import numpy as np

    value = params.get(name, default)
    if value is None:
        raise ParameterError(name, "missing")
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(name, f"expected {length} numbers, got {value!r}") from None
    if arr.size != length:
        raise ParameterError(name, f"expected {length} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, "must be finite")
    if nonnegative and np.any(arr < 0):
        raise ParameterError(name, "must be >= 0")
    return arr


def get_bool(params: Mapping[str, Any], name: str, default: bool | None = None) -> bool:
    value = params.get(name, default)
    if not isinstance(value, bool):
        raise ParameterError(name, f"expected true/false, got {value!r}")
    return value
