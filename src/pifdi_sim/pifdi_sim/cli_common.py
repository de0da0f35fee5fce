"""Command-line helpers shared by the pifdi commands (params files, overrides, logging)."""
from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

import yaml

log = logging.getLogger("pifdi")


def add_params_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--params", action="append", default=[], metavar="FILE",
                    help="extra ROS 2 params file merged after config/{airframe,sim,fdi}.yaml (repeatable)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override one parameter, e.g. --set detector.threshold_n_m=0.12 (value parsed as YAML)")


def parse_overrides(items: list[str]) -> dict[str, Any]:
    out = {}
    for it in items:
        if "=" not in it:
            raise SystemExit(f"--set expects NAME=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def setup_logging(quiet: bool = False) -> None:
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO, stream=sys.stderr,
                        format="[%(levelname)s] [%(name)s]: %(message)s")


class Progress:
    """A one-line progress bar on stderr (only when it is a terminal, else a log line per 10 %)."""

    def __init__(self, label: str, enabled: bool = True):
        self.label, self.enabled = label, enabled
        self.tty = sys.stderr.isatty()
        self._last_decile = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        frac = min(1.0, done / total)
        if self.tty:
            n = int(frac * 30)
            sys.stderr.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f} %")
            sys.stderr.flush()
        else:
            dec = int(frac * 10)
            if dec != self._last_decile:
                self._last_decile = dec
                log.info("%s: %d %%", self.label, dec * 10)

    def done(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")
