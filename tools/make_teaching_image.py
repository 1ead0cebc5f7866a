"""docs/teaching.png: the teaching scene of the demo in Meshcat (the FR3
with the wiping tool over the pipe, the damping region around the pipe's
real cylinder), rendered by headless Chromium from a replay page.

    .venv/bin/python tools/make_teaching_image.py
"""

import pathlib
import shutil
import subprocess
import sys
import tempfile

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from kinteach_drake import robot, teach

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"


def main() -> int:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("make_teaching_image: needs headless Chromium (`chromium`) "
              "on PATH", file=sys.stderr)
        return 1
    meshcat = Meshcat()
    teach.SetDefaultCamera(meshcat)
    params = teach.ImpactAwareParams(
        surfaces=(teach.pipe_scene_surface(),), p_ths=0.15)
    teaching = teach.MakeTeachingDiagram(
        params=params, environment="pipe", meshcat=meshcat,
        hand_force=lambda t: np.array([0.0, 0.0, -15.0]))
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, robot.solve_tcp_pose(
        teaching.plant, [0.5, -0.1, 0.40]))
    teaching.visualizer.StartRecording()
    # 0.4 s: the tool inside the region, braked above the pipe's top (a
    # constant push held longer slides it around the cylinder, see the
    # README's known limits).
    simulator.AdvanceTo(0.4)
    teaching.visualizer.PublishRecording()
    with tempfile.TemporaryDirectory() as folder:
        folder = pathlib.Path(folder)
        html = teach.WriteReplayHtml(meshcat, folder / "replay.html")
        png = folder / "teaching.png"
        subprocess.run(
            [chromium, "--headless=new", "--no-sandbox", "--disable-gpu",
             "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
             "--no-first-run", "--disable-background-networking",
             f"--user-data-dir={folder / 'profile'}",
             "--window-size=1100,700", "--virtual-time-budget=8000",
             f"--screenshot={png}", html.as_uri()],
            check=True, capture_output=True, timeout=180)
        DOCS.mkdir(exist_ok=True)
        shutil.copyfile(png, DOCS / "teaching.png")
    print(f"wrote {DOCS / 'teaching.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
