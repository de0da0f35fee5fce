"""Shared test set-up: headless plotting, project paths."""
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
REPO = Path(__file__).resolve().parents[1]
for sub in ("src/pifdi_estimators", "src/pifdi_sim"):
    p = str(REPO / sub)
    if p not in sys.path:
        sys.path.insert(0, p)
