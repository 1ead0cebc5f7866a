"""Writes the notebooks in notebooks/ (thin: they import from the package).

Run from the repository root: python tools/make_notebooks.py
Each notebook reads KINTEACH_TEST_MODE=1 (set by tests/test_notebooks.py)
to shorten its simulations.
"""

import pathlib

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = pathlib.Path(__file__).resolve().parents[1] / "notebooks"

SETUP = """import os, pathlib, tempfile
TEST_MODE = os.environ.get("KINTEACH_TEST_MODE") == "1"
OUT = pathlib.Path(tempfile.mkdtemp() if TEST_MODE else "out/notebooks")
OUT.mkdir(parents=True, exist_ok=True)
from IPython.display import Image, display"""

NOTEBOOKS = {
    "01_damping_law.ipynb": [
        new_markdown_cell(
            "# The damping law (paper §IV-A, Fig. 2)\n\n"
            "A point mass η ξ̈ + d(ξ) ξ̇ = 0 reaches ξ1 at speed ξ̇1 exactly "
            "when d = δ·h((ξ0 − ξ)/(ξ0 − ξ1)) with δ from eq. 9. This "
            "notebook reproduces Fig. 2 and the 1-D stop for the five "
            "profiles, and checks eq. 9 against an ODE integration."),
        new_code_cell(SETUP),
        new_code_cell(
            "from kinteach_drake.teach import damping  # no Drake needed\n"
            "for name, profile in damping.PROFILES.items():\n"
            "    delta = damping.damping_coefficient(5.0, 0.2, 0.0, -0.5, "
            "-0.002, profile)\n"
            "    t1 = damping.arrival_time(0.2, 0.0, -0.5, -0.002, profile)\n"
            "    print(f'{name}: delta = {delta:7.2f} N·s/m, arrival "
            "{t1:.3f} s')"),
        new_code_cell(
            "from kinteach_drake.experiments.damping_law import "
            "run_damping_law\n"
            "summary = run_damping_law(OUT)\n"
            "display(Image(str(OUT / 'fig2.png')))\n"
            "display(Image(str(OUT / 'stop_1d.png')))"),
        new_code_cell(
            "import numpy as np\n"
            "from scipy.integrate import solve_ivp\n"
            "profile = damping.PROFILES['h5']\n"
            "delta = damping.damping_coefficient(5.0, 0.2, 0.0, -0.5, -0.002,"
            " profile)\n"
            "x = lambda y: min(max((0.2 - y[0]) / 0.2, 0.0), 1.0)\n"
            "rhs = lambda t, y: [y[1], -delta * profile.h(x(y)) * y[1] / 5.0]"
            "\n"
            "hit = lambda t, y: y[0]; hit.terminal = True\n"
            "sol = solve_ivp(rhs, [0, 10], [0.2, -0.5], events=hit, "
            "rtol=1e-10, atol=1e-12)\n"
            "print('speed at ξ1:', sol.y_events[0][0][1], 'm/s (target "
            "-0.002)')"),
    ],
    "02_impact_aware_teaching.ipynb": [
        new_markdown_cell(
            "# Impact-aware teaching: Experiment A (paper §VI-A, Fig. 4)\n\n"
            "The TCP moves straight down toward a virtual plane; at 0.35 m "
            "the impact-aware compliance law (eq. 3) takes over with no "
            "external force. Free motion, constant damping and the "
            "state-dependent law (two inertia models) are compared."),
        new_code_cell(SETUP),
        new_code_cell(
            "from pydrake.geometry import StartMeshcat\n"
            "meshcat = StartMeshcat()  # open the printed URL to watch"),
        new_code_cell(
            "from pydrake.systems.analysis import Simulator\n"
            "from kinteach_drake import robot\n"
            "from kinteach_drake.teach import MakeTeachingDiagram\n"
            "from kinteach_drake.experiments.free_motion import Setup, "
            "Method, method_params\n"
            "setup = Setup()\n"
            "teaching = MakeTeachingDiagram(params=method_params(setup, "
            "Method('state_dependent', profile='h5', inertia='constrained'))"
            ", meshcat=meshcat)\n"
            "q0 = robot.solve_tcp_pose(teaching.plant, setup.start)\n"
            "v = robot.joint_velocity_for_tcp_velocity(teaching.plant, "
            "q0, [0, 0, -0.5])\n"
            "simulator = Simulator(teaching.diagram)\n"
            "context = simulator.get_mutable_context()\n"
            "teaching.SetInitialState(context, q0, v)\n"
            "teaching.visualizer.StartRecording()\n"
            "simulator.AdvanceTo(0.2 if TEST_MODE else 6.0)\n"
            "teaching.visualizer.PublishRecording()\n"
            "t, zeta = teaching.logs(context)['zeta']\n"
            "print(f'ζ after {t[-1]:.1f} s: {zeta[-1] * 1000:.1f} mm')"),
        new_code_cell(
            "from kinteach_drake.experiments import free_motion\n"
            "from kinteach_drake.experiments.free_motion import Method\n"
            "# Every speed and law of Fig. 4; in test mode free motion and h2 "
            "at 0.5 m/s.\n"
            "short = dict(v0s=(0.5,), methods=(Method('free'), Method("
            "'state_dependent', profile='h2', inertia='constrained')))\n"
            "summary = free_motion.run_free_motion(OUT, **(short if TEST_MODE "
            "else {}))\n"
            "for run in summary['runs']:\n"
            "    print(run['method'], run['profile'], run['inertia'], "
            "run['v0'], run['touchdown_speed'], run['stop_gap'])\n"
            "display(Image(str(OUT / 'fig4.png')))"),
    ],
    "03_operator_comparison.ipynb": [
        new_markdown_cell(
            "# Method comparison with simulated participants (paper §VI-B, "
            "Table I)\n\n"
            "Simulated participants wipe the pipe with four teaching modes: "
            "gravity compensation, a potential field, constant damping and "
            "state-dependent damping. The study is seeded and reproducible; "
            "`kinteach experiment comparison --jobs 2` runs the full "
            "11 × 4 × 4 version."),
        new_code_cell(SETUP),
        new_code_cell(
            "from kinteach_drake.teach import study_participants\n"
            "for person in study_participants(3, seed=0):\n"
            "    print(person)"),
        new_code_cell(
            "from kinteach_drake.experiments import comparison\n"
            "summary = comparison.run_comparison(\n"
            "    OUT, participants=1 if TEST_MODE else 11,\n"
            "    cycles=1 if TEST_MODE else 4, seed=3 if TEST_MODE else 0,\n"
            "    jobs=1 if TEST_MODE else 2)\n"
            "for method, medians in summary['medians'].items():\n"
            "    print(method, medians)\n"
            "print((OUT / 'table1.md').read_text())\n"
            "display(Image(str(OUT / 'comparison.png')))"),
    ],
    "04_time_optimal_execution.ipynb": [
        new_markdown_cell(
            "# From recording to time-optimal execution (paper §V, §VI-C, "
            "Fig. 6)\n\n"
            "The simulated operator teaches a wiping task with three "
            "touch-downs; the recording is turned into a path, the "
            "time-optimal contact-aware parameterization is computed with "
            "Drake's MathematicalProgram, and the reference is executed "
            "with PD+ control."),
        new_code_cell(SETUP),
        new_code_cell(
            "from kinteach_drake.experiments import wiping\n"
            "summary = wiping.run_wiping(OUT, progress=print)\n"
            "objects = summary.pop('_objects')\n"
            "print({k: summary[k] for k in ('teaching_duration_s', "
            "'executed_duration_s', 'speedup', 'topp_build_s', "
            "'topp_solve_s', 'max_joint_velocity_ratio', "
            "'max_torque_ratio')})\n"
            "display(Image(str(OUT / 'fig6.png')))"),
        new_code_cell(
            "# The same steps through the library API, on the saved "
            "recording.\n"
            "import numpy as np\n"
            "from kinteach_drake.record import load_demonstration\n"
            "from kinteach_drake.plan import (TOPPLimits, extract_path, "
            "resample,\n"
            "                                 solve_topp)\n"
            "demo = load_demonstration(OUT / 'recording.npz')\n"
            "path = extract_path(demo, n_points=350)\n"
            "# the FR3's complete limit set (fr3) and the paper's (paper)\n"
            "from kinteach_drake.execute import check_trajectory, "
            "contacts_of\n"
            "for preset in ('fr3', 'paper'):\n"
            "    limits = TOPPLimits.preset(preset, contact_speed=0.01, "
            "contact_neighbors=3)\n"
            "    result = solve_topp(path, limits=limits)\n"
            "    trajectory = resample(path, result)\n"
            "    check = check_trajectory(trajectory, limits, "
            "contacts=contacts_of(path, result))\n"
            "    print(f'{preset}: {len(demo.contacts)} transitions, "
            "traversal {result.traversal_time:.2f} s, TOPP "
            "{1000 * result.total_time:.0f} ms; 1 kHz check: worst "
            "ratio {check.worst:.3f}')\n"
            "    print(check.table())"),
    ],
}


def main():
    ROOT.mkdir(exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        notebook = new_notebook(cells=cells, metadata={
            "kernelspec": {"name": "python3", "display_name": "Python 3",
                           "language": "python"}})
        nbformat.write(notebook, ROOT / name)
        print(f"wrote notebooks/{name}")


if __name__ == "__main__":
    main()
