"""A Meshcat replay opens in a real browser (headless Chromium): the page
renders the scene and logs no JavaScript error.

``make test`` installs Chromium when it is missing and it can (as root or
with password-less sudo, tools/ensure_chromium.sh). Without it the browser
test is skipped, saying how to install it; under ``CI=true`` it fails
instead of skipping."""

import os
import pathlib
import re
import shutil
import signal
import subprocess

import numpy as np
import pytest
from matplotlib.image import imread
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from kinteach_drake import robot, teach
from kinteach_drake.teach import ImpactAwareParams

INSTALL_CHROMIUM = (
    "install Debian's headless Chromium: `sudo apt-get update && sudo "
    "apt-get install -y chromium` (or run `make test` as root or with "
    "password-less sudo, which installs it)")


def on_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def find_chromium():
    """The Chromium executable on PATH, or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="session")
def chromium():
    """The Chromium executable; skips the test without one (fails under
    CI=true: there the browser test must run)."""
    found = find_chromium()
    if found:
        return found
    if on_ci():
        pytest.fail("headless Chromium (`chromium`) is not on PATH, and under "
                    "CI=true the browser test must run, not be skipped: "
                    + INSTALL_CHROMIUM, pytrace=False)
    pytest.skip("headless Chromium (`chromium`) is not on PATH; to run this "
                "test, " + INSTALL_CHROMIUM)


# Chromium's --virtual-time-budget now and then never expires (a known
# headless bug: the process neither screenshots nor exits; on this machine
# 2 runs in 20, each otherwise done in 3-9 s). Such a run is killed
# after HANG_S and the page rendered again, with a fresh profile, up to
# ATTEMPTS times; a page that hangs every time fails the test.
HANG_S, ATTEMPTS = 60, 3


def render(chromium, html: pathlib.Path, png: pathlib.Path,
           profile: pathlib.Path):
    """Screenshot of ``html`` and the console messages Chromium logged."""
    for attempt in range(ATTEMPTS):
        process = subprocess.Popen(
            [chromium, "--headless=new", "--no-sandbox", "--disable-gpu",
             "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
             "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={profile}-{attempt}",
             "--enable-logging=stderr", "--v=0", "--window-size=1000,700",
             "--virtual-time-budget=8000", f"--screenshot={png}",
             html.as_uri()], stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            _, stderr = process.communicate(timeout=HANG_S)
        except subprocess.TimeoutExpired:
            # The browser and its renderer and GPU processes.
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            continue
        console = [line for line in stderr.splitlines()
                   if ":CONSOLE" in line]
        return process.returncode, console
    pytest.fail(f"headless Chromium hung (no exit within {HANG_S} s) in "
                f"all {ATTEMPTS} attempts to render {html}", pytrace=False)


@pytest.fixture(scope="module")
def replay_page(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    meshcat = Meshcat()
    teach.SetDefaultCamera(meshcat)
    params = ImpactAwareParams(surfaces=(teach.pipe_surface(),),
                               p_ths=0.15)
    teaching = teach.MakeTeachingDiagram(
        params=params, environment="pipe", meshcat=meshcat,
        hand_force=lambda t: np.array([0.0, 0.0, -15.0]))
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, robot.solve_tcp_pose(
        teaching.plant, [0.5, -0.1, 0.40]))
    teaching.visualizer.StartRecording()
    simulator.AdvanceTo(1.0)
    teaching.visualizer.PublishRecording()
    return teach.WriteReplayHtml(meshcat, out / "replay.html"), out


def test_replay_renders_in_headless_chromium(chromium, replay_page):
    # (``chromium`` first, a session fixture: it skips before the module's
    # replay is simulated.)
    html, out = replay_page
    assert html.stat().st_size < teach.MAX_REPLAY_BYTES
    code, console = render(chromium, html, out / "shot.png",
                           out / "profile")
    assert code == 0
    errors = [line for line in console
              if re.search(r"error|uncaught|failed", line, re.I)]
    assert errors == [], errors
    image = imread(out / "shot.png")[..., :3]
    assert image.shape[0] >= 600 and image.shape[1] >= 900
    # Not blank: many distinct colours, and the scene (arm, pipe, region)
    # differs from the background over a real area.
    colours = np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200
    background = np.median(image.reshape(-1, 3), axis=0)
    different = np.linalg.norm(image - background, axis=2) > 0.15
    assert different.mean() > 0.01


def test_too_large_a_replay_is_refused(tmp_path):
    meshcat = Meshcat()
    with pytest.raises(ValueError, match="replay: the page would be"):
        teach.WriteReplayHtml(meshcat, tmp_path / "x.html", max_bytes=10)
    assert not (tmp_path / "x.html").exists()
