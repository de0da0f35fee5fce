"""Read ROS 2 parameter files without ROS, so the core and the nodes share one source.

A ROS 2 params file maps node names (or the wildcard ``/**``) to a ``ros__parameters``
dictionary. Nested dictionaries become dotted parameter names, exactly as rclpy does
(``airframe: {mass_kg: 2.0}`` -> ``airframe.mass_kg``).

:func:`load_params` merges the wildcard section and then the node's own section of each
file, in order, so later files override earlier ones.
"""
from __future__ import annotations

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


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The flat dotted parameters as the nested dict a params file holds under
    ``ros__parameters`` (tuples and arrays as lists): the inverse of reading one."""
    root: dict[str, Any] = {}
    for k, v in flat.items():
        node = root
        parts = k.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = v.tolist() if hasattr(v, "tolist") else list(v) if isinstance(v, tuple) else v
    return root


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


def merge_sections(sections: Mapping[str, Mapping[str, Any]], node_name: str | None = None) -> dict[str, Any]:
    """The ``/**`` section, then ``node_name``'s, of one file's ``{section: {name: value}}``."""
    merged: dict[str, Any] = {}
    for key in ("/**", "**"):
        merged.update(sections.get(key, {}))
    if node_name:
        for key in _node_keys(node_name):
            merged.update(sections.get(key, {}))
    return merged


def load_params(paths: Iterable[str | os.PathLike], node_name: str | None = None) -> dict[str, Any]:
    """Merge the ``/**`` and ``node_name`` sections of each file (later files win)."""
    merged: dict[str, Any] = {}
    for p in paths:
        merged.update(merge_sections(read_params_file(p), node_name))
    return merged


def default_param_files() -> list[Path]:
    """pifdi_estimators' own params files, in override order: airframe.yaml, fdi.yaml.

    (The simulator's list, with its sim.yaml between them, is
    ``pifdi_sim.config_paths.default_param_files()``.)"""
    d = config_dir()
    return [d / "airframe.yaml", d / "fdi.yaml"]
