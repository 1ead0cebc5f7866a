"""``kinteach inspect``: summary, plot, and every validation error as exit
code 2 with one line (in-process through ``cli.main``, and once as the
installed command in a real process)."""

import re
import subprocess

import numpy as np
import pytest
from test_recording import BAD_FILES, make_demo, write_bad_file

from kinteach_drake.record import Demonstration, add_contact


@pytest.fixture
def kinteach(run_kinteach_in_process):
    return lambda *args: run_kinteach_in_process("inspect", *args)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """The simulated touch-down, with one contact annotated by hand."""
    from test_contacts import simulate_touchdown

    state_log, torque_log, wrench_log, _ = simulate_touchdown()
    demo = Demonstration.from_vector_logs(
        state_log, torque_log=torque_log, wrench_log=wrench_log)
    demo = add_contact(demo, 1.5, "touchdown", normal=[0, 0, 1])
    folder = tmp_path_factory.mktemp("recording")
    return demo.save(folder / "touchdown.csv"), demo


def test_summary(kinteach, recording):
    path, demo = recording
    code, out, err = kinteach(path)
    assert code == 0, err
    assert "samples   1801" in out
    assert "duration  1.8000 s" in out
    assert "rate      1000.00 Hz" in out
    assert "channels  q, dq, tau, wrench" in out
    annotated = out.split("annotated contacts: 1")[1].split("detected")[0]
    assert "touchdown  t =    1.5000 s  (sample 1500)" in annotated
    detected = out.split("detected contacts: 2")[1]
    times = [float(x) for x in re.findall(r"t = +([0-9.]+) s", detected)]
    kinds = re.findall(r"^  (touchdown|liftoff)", detected, re.M)
    assert kinds == ["touchdown", "liftoff"]
    # The tip touches the table at 0.334 s and leaves it at 1.135 s.
    assert abs(times[0] - 0.334) <= 0.01 and abs(times[1] - 1.135) <= 0.01


def test_plot(kinteach, recording, tmp_path):
    path, _ = recording
    figure = tmp_path / "fig6.png"
    code, out, err = kinteach(path, "--plot", figure, "--source", "torque")
    assert code == 0, err
    assert "from the external torque estimated from tau" in out
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert figure.stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["fig6.png"]
    code, _, err = kinteach(path, "--plot", tmp_path / "no" / "fig.png")
    assert code == 2 and "does not exist" in err


def test_recording_without_force_or_torque(kinteach, tmp_path):
    path = make_demo(channels=()).save(tmp_path / "positions.npz")
    code, out, err = kinteach(path, "--plot", tmp_path / "q.png")
    assert code == 0, err
    assert "annotated contacts: 2" in out
    assert "detected contacts: not detected" in out
    assert (tmp_path / "q.png").exists()


def test_thresholds_from_the_command_line(kinteach, recording):
    path, _ = recording
    code, out, _ = kinteach(path, "--force-threshold", "1e5")
    assert code == 0 and "detected contacts: 0" in out
    code, _, err = kinteach(path, "--cutoff-hz", "-3")
    assert code == 2 and "--cutoff-hz: expected a positive number" in err


def test_time_unit_ns(kinteach, tmp_path):
    demo = make_demo(channels=("wrench",), contacts=False)
    t_ns = 1_700_000_000_000_000_000 + np.arange(demo.num_samples) * 10 ** 6
    header = ["time"] + [f"q_{i}" for i in range(7)] + \
        [f"O_F_ext_hat_K_{i}" for i in range(6)]
    lines = [",".join(header)] + [
        ",".join([str(ns)] + [repr(x) for x in row])
        for ns, row in zip(t_ns, np.hstack([demo.q, demo.wrench]).tolist())]
    path = tmp_path / "franka.csv"
    path.write_text("\n".join(lines) + "\n")
    for flags in (["--time-unit", "ns"], []):  # integer ns stamps: auto
        code, out, err = kinteach(path, *flags)
        assert code == 0, err
        assert "duration  0.0490 s" in out
    code, _, err = kinteach(path, "--time-unit", "s")
    assert code == 2 and "--time-unit ns" in err


def test_duplicate_rows_warn(kinteach, tmp_path):
    path = make_demo().save(tmp_path / "demo.csv")
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:5] + [lines[4]] + lines[5:]) + "\n")
    code, out, err = kinteach(path)
    assert code == 0
    # (The noise-only wrench of this file may add detection warnings.)
    assert ("kinteach: warning: demo.csv: dropped 1 exact duplicate rows"
            in err.strip().splitlines())
    assert "samples   50" in out


@pytest.mark.parametrize("case", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_validation_errors_exit_2_with_one_line(kinteach, tmp_path, case):
    path = write_bad_file(tmp_path, case)
    code, out, err = kinteach(path)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("kinteach: error: ")
    assert re.search(case[3], lines[0]), lines[0]


def test_missing_file(kinteach, tmp_path):
    code, _, err = kinteach(tmp_path / "none.csv")
    assert code == 2 and err.strip().endswith("none.csv: no such file")


def test_installed_command(installed_kinteach, tmp_path):
    # A real process: bad input exits 2 with the one line and no traceback
    # (nothing but that line on stderr); good input exits 0.
    case = next(c for c in BAD_FILES if c[0] == "nan")
    path = write_bad_file(tmp_path, case)
    result = subprocess.run(
        [installed_kinteach, "inspect", str(path)],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "kinteach: error: a.csv, line 5, column 'q3': value is nan (NaN/inf "
        "are not allowed); remove or repair that sample")
    good = make_demo().save(tmp_path / "good.npz")
    result = subprocess.run(
        [installed_kinteach, "inspect", str(good)],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "annotated contacts: 2" in result.stdout
