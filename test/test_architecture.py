"""Architecture rules: the core never imports rclpy; the estimators never import the simulator."""
import subprocess
import sys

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
