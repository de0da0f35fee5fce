"""Test the package as installed: `colcon test` runs `python -m pytest` in the package's
source folder, which puts that folder first on sys.path and would shadow the install
space (on PYTHONPATH) with the source. Drop it, unless the package is importable only
from there (a bare source checkout)."""
import importlib.util
import os
import sys
from pathlib import Path

_folder = Path(__file__).resolve().parents[1]


def _is_folder(entry: str) -> bool:
    try:
        return Path(entry or os.getcwd()).resolve() == _folder
    except OSError:
        return False


_kept = [p for p in sys.path if not _is_folder(p)]
if len(_kept) != len(sys.path):
    _saved, sys.path[:] = list(sys.path), _kept
    if importlib.util.find_spec("pifdi_sim") is None:
        sys.path[:] = _saved
