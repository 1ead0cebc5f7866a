"""JointPath extraction from a demonstration (paper §V-B)."""

import numpy as np
import pytest
from scipy import signal

from kinteach_drake import robot
from kinteach_drake.plan import JointPath, extract_path
from kinteach_drake.record import Demonstration, add_contact, detect_contacts

RATE_HZ = 1000.0
MOTION = (1.0, 5.0)  # s: stationary before and after


def demo_with_stationary_ends(contacts=((2.0, "touchdown"),
                                        (3.5, "liftoff"))):
    """q(t): at rest until 1 s, a smooth motion until 5 s, at rest until
    6 s; encoder-like noise of 1e-6 rad."""
    t = np.arange(0.0, 6.0, 1.0 / RATE_HZ)
    phase = np.clip((t - MOTION[0]) / (MOTION[1] - MOTION[0]), 0, 1)
    smooth = phase ** 3 * (10 - 15 * phase + 6 * phase ** 2)  # 0 → 1, C²
    direction = np.array([0.4, -0.3, 0.5, 0.6, -0.4, 0.5, 0.8])
    q = robot.FR3_READY_Q + np.outer(smooth, direction) + \
        0.05 * np.sin(2 * np.pi * smooth)[:, None] * np.roll(direction, 2)
    q += np.random.default_rng(0).normal(0, 1e-6, q.shape)
    demo = Demonstration.from_arrays(t, q)
    for time, kind in contacts:
        demo = add_contact(demo, time, kind, normal=[0, 0, 1])
    return demo


@pytest.fixture(scope="module")
def demo():
    return demo_with_stationary_ends()


@pytest.mark.parametrize("cutoff", [None, 10.0])
def test_spline_passes_through_the_kept_samples(demo, cutoff):
    path = extract_path(demo, filter_cutoff_hz=cutoff)
    q = demo.q if cutoff is None else signal.filtfilt(
        *signal.butter(2, cutoff / (0.5 * RATE_HZ)), demo.q, axis=0)
    np.testing.assert_allclose(path.q, q[path.sample_index], atol=1e-12)
    np.testing.assert_allclose(path.position(path.s), path.q, atol=1e-12)
    assert isinstance(path, JointPath)


def test_contacts_are_kept(demo):
    path = extract_path(demo)
    assert [c.kind for c in path.contacts] == ["touchdown", "liftoff"]
    for contact, original in zip(path.contacts, demo.contacts):
        assert path.sample_index[contact.index] == original.index
        assert contact.s == path.s[contact.index]
        assert contact.time == original.time
        np.testing.assert_array_equal(contact.normal, [0, 0, 1])
    assert path.contacts[0].s < path.contacts[1].s


def test_stationary_prefix_and_suffix_are_removed(demo):
    eps = 1e-4
    path = extract_path(demo, eps=eps)
    times = demo.t[path.sample_index]
    # One knot stands for the rest before the motion; none after it.
    assert times[0] == 0.0 and times[1] > MOTION[0]
    assert times[-1] <= MOTION[1]
    steps = np.linalg.norm(np.diff(path.q, axis=0), axis=1)
    assert np.all(steps >= eps)


def test_about_n_points_evenly_spaced(demo):
    for n_points in (50, 350):
        path = extract_path(demo, n_points=n_points)
        assert n_points - 2 <= path.num_knots <= n_points + 2
        spacing = np.diff(path.s)
        assert spacing.max() < 1.6 / (n_points - 1)


def test_s_is_monotone_normalised_arc_length(demo):
    path = extract_path(demo)
    assert path.s[0] == 0.0 and path.s[-1] == 1.0
    assert np.all(np.diff(path.s) > 0)
    steps = np.linalg.norm(np.diff(path.q, axis=0), axis=1)
    np.testing.assert_allclose(np.diff(path.s) * path.length, steps,
                               rtol=1e-12)
    np.testing.assert_allclose(path.length, np.sum(steps))


def test_derivatives_match_finite_differences_of_the_spline(demo):
    path = extract_path(demo)
    s = np.linspace(0.01, 0.99, 97)
    h = 1e-6
    np.testing.assert_allclose(
        path.velocity(s), (path.position(s + h) - path.position(s - h)) /
        (2 * h), atol=1e-5 * np.abs(path.velocity(s)).max())
    np.testing.assert_allclose(
        path.acceleration(s), (path.velocity(s + h) - path.velocity(s - h)) /
        (2 * h), atol=1e-5 * np.abs(path.acceleration(s)).max())
    # ‖q′(s)‖ ≈ L for an arc-length parameterisation (ṡ has a meaning).
    speed = np.linalg.norm(path.velocity(s), axis=1)
    assert np.all(np.abs(speed / path.length - 1) < 0.05)


def test_slow_motion_survives_stationary_removal():
    """Each step (1e-5 rad) is below eps, the whole motion is not."""
    t = np.arange(0, 4, 1e-3)
    q = robot.FR3_READY_Q + np.outer(t, np.full(7, 1e-2 / 7 ** 0.5))
    eps = 1e-4
    path = extract_path(Demonstration.from_arrays(t, q), eps=eps,
                        filter_cutoff_hz=None, n_points=1000)
    assert path.num_knots > 350
    total = np.linalg.norm(q[-1] - q[0])
    # The path stops at the last sample ≥ eps beyond its predecessor.
    assert total - eps <= path.length <= total


def test_contact_while_at_rest_is_kept_and_shares_its_knot():
    """Touch-down and lift-off during the rest before the motion: both are
    kept, on one knot."""
    demo = demo_with_stationary_ends(((0.3, "touchdown"), (0.6, "liftoff"),
                                      (2.0, "touchdown")))
    path = extract_path(demo)
    first, second, third = path.contacts
    assert first.index == second.index == 0
    assert path.sample_index[0] == demo.contacts[0].index
    assert third.index > 0


def test_contact_knot_not_crowded_by_neighbours(demo):
    path = extract_path(demo, n_points=50)
    for contact in path.contacts:
        gaps = np.diff(path.s)[max(0, contact.index - 1):contact.index + 1]
        assert gaps.min() >= 0.5 / 49 * 0.9


def test_simulated_touchdown_knot_is_on_the_table():
    """On a Drake recording, the touch-down knot puts the tool tip on the
    table (within 1 mm), with and without filtering."""
    from test_contacts import simulate_touchdown

    state_log, _, wrench_log, table_top = simulate_touchdown()
    demo = Demonstration.from_vector_logs(state_log, wrench_log=wrench_log)
    demo = demo.with_contacts(detect_contacts(demo))
    plant = robot.MakeFr3Plant()
    context = plant.CreateDefaultContext()
    for cutoff in (None, 10.0):
        path = extract_path(demo, filter_cutoff_hz=cutoff)
        touchdown = path.contacts[0]
        plant.SetPositions(context, path.q[touchdown.index])
        z = robot.GetTcpFrame(plant).CalcPoseInWorld(context) \
            .translation()[2]
        assert abs(z - (table_top + 0.01)) < 1e-3  # tip sphere radius 1 cm


def test_errors(demo):
    t = np.arange(0, 1, 1e-3)
    still = Demonstration.from_arrays(t, np.tile(robot.FR3_READY_Q,
                                                 (t.size, 1)))
    with pytest.raises(ValueError, match="barely moved"):
        extract_path(still)
    tiny = Demonstration.from_arrays(
        t, robot.FR3_READY_Q + np.outer(t, np.full(7, 1e-3)))
    with pytest.raises(ValueError, match="only 3 samples remain"):
        extract_path(tiny, eps=1e-3, filter_cutoff_hz=None, min_length=0)
    with pytest.raises(ValueError, match="n_points"):
        extract_path(demo, n_points=3)
    with pytest.raises(ValueError, match="eps"):
        extract_path(demo, eps=-1.0)
    with pytest.raises(ValueError, match="filter_cutoff_hz"):
        extract_path(demo, filter_cutoff_hz=500.0)
    with pytest.raises(ValueError, match="filter_order"):
        extract_path(demo, filter_order=0)
