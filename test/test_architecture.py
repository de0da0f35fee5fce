"""Architecture rules: the core never imports rclpy; the estimators never import the simulator;
nothing outside pifdi_estimators imports its private names."""
import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUTSIDE_THE_ESTIMATORS = ("src/pifdi_sim", "bench", "scripts")

CORE = ["pifdi_estimators.params", "pifdi_estimators.airframe", "pifdi_estimators.frames", "pifdi_estimators.rotor",
        "pifdi_estimators.wind_ekf", "pifdi_estimators.wind_moment", "pifdi_estimators.dob",
        "pifdi_estimators.isolation", "pifdi_estimators.detection", "pifdi_estimators.pipeline",
        "pifdi_estimators.moment_rls", "pifdi_sim.plant.dynamics", "pifdi_sim.plant.wind", "pifdi_sim.plant.control",
        "pifdi_sim.plant.faults", "pifdi_sim.plant.sensors", "pifdi_sim.plant.simulation",
        "pifdi_sim.experiments.montecarlo.draw", "pifdi_sim.experiments.montecarlo.runner",
        "pifdi_sim.experiments.montecarlo.metrics", "pifdi_sim.experiments.montecarlo.tables",
        "pifdi_sim.experiments.montecarlo.cli"]


def test_core_modules_do_not_import_rclpy_and_estimators_do_not_import_the_sim():
    code = ("import sys, importlib\n"
            f"for m in {CORE!r}: importlib.import_module(m)\n"
            "bad = [m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.')]\n"
            "assert not bad, bad\n"
            "import pifdi_estimators.nodes.fault_isolator_node, pifdi_estimators.nodes.wind_ekf_node, "
            "pifdi_estimators.nodes.dob_node\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    code2 = ("import sys, importlib\n"
             "import pifdi_estimators.pipeline, pifdi_estimators.nodes.fault_isolator_node\n"
             "bad = [m for m in sys.modules if m.startswith('pifdi_sim')]\n"
             "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code2], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_estimator_imports(source: str, where: str = "<source>") -> list[str]:
    """The imports of ``source`` that reach a private name of pifdi_estimators:
    ``from pifdi_estimators.x import _y``, ``from pifdi_estimators.x._y import z`` and
    ``import pifdi_estimators.x._y`` (at any depth, also inside functions)."""
    bad = []
    for node in ast.walk(ast.parse(source, where)):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            parts = node.module.split(".")
            names = [a.name for a in node.names]
            if parts[0] == "pifdi_estimators" and (any(map(_is_private, parts)) or any(map(_is_private, names))):
                bad.append(f"{where}:{node.lineno}: from {node.module} import {', '.join(names)}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "pifdi_estimators" and any(map(_is_private, parts)):
                    bad.append(f"{where}:{node.lineno}: import {a.name}")
    return bad


def test_the_private_import_check_sees_every_form():
    src = ("from pifdi_estimators.frames import _outer\n"
           "def f():\n"
           "    from pifdi_estimators.nodes._helpers import run\n"
           "    import pifdi_estimators.nodes._helpers\n"
           "    from pifdi_estimators import _checks\n"
           "from pifdi_estimators.frames import quat_mul\n"
           "from pifdi_estimators import __version__\n"
           "from ._local import x\n")
    assert [b.split(": ", 1)[0] for b in private_estimator_imports(src)] == [
        "<source>:1", "<source>:3", "<source>:4", "<source>:5"]


def test_nothing_outside_the_estimators_imports_their_private_names():
    files = sorted(p for d in OUTSIDE_THE_ESTIMATORS for p in (REPO / d).rglob("*.py")
                   if not {"build", "install"} & set(p.relative_to(REPO).parts))
    assert len(files) > 20
    bad = [b for p in files for b in private_estimator_imports(p.read_text(), str(p.relative_to(REPO)))]
    assert not bad, "private names of pifdi_estimators imported from outside:\n" + "\n".join(bad)
