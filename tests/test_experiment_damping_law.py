"""`kinteach experiment damping-law`: the files it writes and what they say."""

import argparse
import json

import pytest

from kinteach_drake.experiments import damping_law
from kinteach_drake.teach import damping

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("damping_law")
    parser = argparse.ArgumentParser()
    damping_law.configure_parser(parser)
    assert damping_law.run(parser.parse_args(["--out", str(out)])) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_writes_figures_and_summary(result):
    out, _ = result
    for name in ("fig2.png", "stop_1d.png"):
        data = (out / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000
    assert sorted(p.name for p in out.iterdir()) == [
        "fig2.png", "stop_1d.png", "summary.json"]  # no temporary leftovers


def test_summary_contents(result):
    _, summary = result
    p = damping_law.DampingLawParameters()
    assert summary["parameters"]["xi_dot1"] == p.xi_dot1
    assert sorted(summary["profiles"]) == ["h1", "h2", "h3", "h4", "h5"]
    for name, row in summary["profiles"].items():
        assert row["arrival_time"] <= row["arrival_time_bound"]
        # With δ of eq. 9, ξ̇ changes by δ·Δξ·H(1)/η over the phase (eq. 7).
        change = row["delta"] * (p.xi0 - p.xi1) * \
            damping.PROFILES[name].H1 / p.eta
        assert change == pytest.approx(p.xi_dot1 - p.xi_dot0, rel=1e-12)
        speeds = [c["approach_speed"] for c in row["closed_loop"]]
        assert speeds == list(p.approach_speeds)
        for case in row["closed_loop"]:
            # The criterion: within 50 % of |v_ths| (at the surface
            # for every profile, at 1 mm for h3–h5).
            assert case["speed_at_surface"] == pytest.approx(-p.xi_dot1,
                                                             rel=0.5)
            if name in ("h3", "h4", "h5"):
                assert case["speed_at_probe"] == pytest.approx(-p.xi_dot1,
                                                               rel=0.5)


def test_default_out_and_bad_out(tmp_path):
    parser = argparse.ArgumentParser()
    damping_law.configure_parser(parser)
    assert parser.parse_args([]).out == "out/damping_law"
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="^--out: "):
        damping_law.run(parser.parse_args(["--out", str(blocker)]))


@pytest.mark.parametrize("field, value", [("approach_speeds", (0.1, -0.2)),
                                          ("probe_distance", 0.5),
                                          ("xi_dot1", 0.01)])
def test_parameters_are_validated(field, value):
    with pytest.raises(ValueError, match=f"^{field}: "):
        damping_law.DampingLawParameters(**{field: value})


def test_cli_registration(monkeypatch, tmp_path, capsys):
    # As the lead registers it in kinteach_drake/cli.py.
    from kinteach_drake import cli
    monkeypatch.setitem(cli.EXPERIMENTS, "damping-law", (
        "kinteach_drake.experiments.damping_law",
        "1-D damping law: Fig. 2 and the stop of a point mass"))
    assert cli.main(["experiment", "damping-law", "--out",
                     str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "fig2.png").exists()
    (tmp_path / "file").write_text("")
    assert cli.main(["experiment", "damping-law", "--out",
                     str(tmp_path / "file")]) == 2
    assert "--out:" in capsys.readouterr().err
