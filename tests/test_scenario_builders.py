"""The scenario builders' registries and the per-tick contact trackers.

- The signal registry covers exactly the reference types of the schema, builds each signal with
  the spec's values (checked against the signal built by hand), and refuses an unknown kind with
  the list of known ones.
- A tracker's gap and sliding point equal the plant-side estimators' (an independent code path:
  numpy 4×4 transforms and :func:`wbc.geometry.sphere_plane` / ``capsule_plane``).
"""

from __future__ import annotations

import typing

import numpy as np
import pytest

from wbc import signals
from wbc.config import ReferenceSpec, SequenceRef, load_scenario
from wbc.contacts import Contact
from wbc.errors import ConfigError
from wbc.estimation import CapsuleTracker, SphereTracker, make_tracker
from wbc.estimation.contact_points import CapsulePlaneEstimator, SpherePlaneEstimator
from wbc.geometry import Capsule, Sphere
from wbc.plant import Plane
from wbc.robots import load
from wbc.scenario import SIGNAL_BUILDERS, build_scenario, build_signal

T = np.linspace(-0.5, 6.0, 131)


def _reference(data: dict) -> typing.Any:
    """A reference spec validated by the schema, as a scenario file would give it."""
    from pydantic import TypeAdapter

    return TypeAdapter(ReferenceSpec).validate_python(data)


def _tags() -> set[str]:
    (union, *_) = typing.get_args(ReferenceSpec)
    return {typing.get_args(m.model_fields["type"].annotation)[0] for m in typing.get_args(union)}


def test_the_signal_registry_covers_every_reference_type_of_the_schema():
    assert set(SIGNAL_BUILDERS) == _tags()


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"type": "constant", "value": -4.0}, signals.Constant(-4.0)),
        ({"type": "step", "time": 1.0, "initial": -5, "final": -15}, signals.Step(1.0, -5, -15)),
        (
            {"type": "square", "first": -5, "second": -15, "period": 2.0, "duty": 0.3, "start": 1},
            signals.Square(first=-5, second=-15, period=2.0, duty=0.3, t_start=1.0),
        ),
        (
            {"type": "sine", "amplitude": 2, "frequency": 0.5, "offset": -10, "phase": 0.2},
            signals.Sine(amplitude=2, frequency=0.5, offset=-10, phase=0.2),
        ),
        (
            {"type": "ramp", "initial": 0, "final": -8, "start": 0.5, "end": 2.5},
            signals.Ramp(initial=0, final=-8, t_start=0.5, t_end=2.5),
        ),
        (
            {
                "type": "sequence",
                "segments": [
                    {"at": 0.0, "value": -5.0},
                    {
                        "at": 2.0,
                        "signal": {
                            "type": "ramp",
                            "initial": -5,
                            "final": -9,
                            "start": 0,
                            "end": 3,
                        },
                    },
                ],
            },
            signals.Sequence(((0.0, -5.0), (2.0, signals.Ramp(-5.0, -9.0, 0.0, 3.0)))),
        ),
    ],
    ids=lambda x: x["type"] if isinstance(x, dict) else "",
)
def test_each_kind_builds_its_signal_with_the_spec_values(data, expected):
    built = build_signal(_reference(data))
    assert type(built) is type(expected)
    for f in ("value", "derivative", "second_derivative"):
        got = [getattr(built, f)(t) for t in T]
        want = [getattr(expected, f)(t) for t in T]
        assert got == want, f


def test_numbers_and_none_are_constants():
    assert build_signal(None) == signals.Constant(0.0)
    assert build_signal(-7) == signals.Constant(-7.0)
    sequence = _reference({"type": "sequence", "segments": [{"at": 0, "value": 1}]})
    assert isinstance(sequence, SequenceRef)
    assert isinstance(build_signal(sequence), signals.Sequence)


def test_an_unknown_kind_is_an_error_listing_the_known_ones():
    class Chirp:
        type = "chirp"

    with pytest.raises(ConfigError) as err:
        build_signal(Chirp())
    assert err.value.field == "type"
    assert "unknown reference type 'chirp'" in str(err.value)
    assert "reference types: constant, step, square, sine, ramp, sequence" in str(err.value)
    with pytest.raises(ConfigError, match="unknown reference type None"):
        build_signal(object())


# --------------------------------------------------------------------------- trackers
@pytest.fixture(scope="module")
def puma():
    return load("puma560")


def _T(R, o):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, o
    return T


def _states(robot, n=25, seed=3):
    rng = np.random.default_rng(seed)
    q0 = robot.pose("two_contacts")
    return [q0 + 0.2 * rng.standard_normal(robot.nq) for _ in range(n)]


@pytest.mark.parametrize("normal", [(0, 0, 1), (0, -1, 0), (0.3, -0.2, 0.9)])
def test_a_sphere_tracker_gives_the_estimators_gap_and_point(puma, normal):
    radius = puma.info.tools["table_tip"][1]
    sphere = Sphere("tip", "table_tip", np.array([0.0, 0.0, 0.0]), radius)
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    plane = Plane(name="p", point=np.array([0.4, -0.1, 0.2]), normal=n, stiffness=6000.0)
    contact = Contact("c", puma, "table_tip", [0, 0, 0], n, 6000.0)
    tracker = make_tracker(puma, contact, sphere, plane, slide=True)
    assert isinstance(tracker, SphereTracker)
    fid = puma.frame_id("table_tip")
    for q in _states(puma):
        kin = puma.kinematics(q, np.zeros(puma.nv))
        est = SpherePlaneEstimator(sphere, plane).estimate(_T(*kin.frame_pose(fid)))
        assert tracker(kin) == pytest.approx(est.distance, abs=1e-14)
        np.testing.assert_allclose(contact.point, est.point_frame, atol=1e-14)


def test_a_capsule_tracker_gives_the_estimators_gap_and_point(puma):
    capsule = Capsule("link", "link3", np.array([0.0, 0.0, -0.05]), np.array([0.3, 0.0, 0.0]), 0.04)
    plane = Plane(
        name="p",
        point=np.array([0.0, 0.0, 0.3]),
        normal=np.array([0.0, 0.0, 1.0]),
        stiffness=6000.0,
    )
    contact = Contact("c", puma, "link3", [0, 0, 0], [0, 0, 1], 6000.0)
    tracker = make_tracker(puma, contact, capsule, plane, slide=True)
    fixed = make_tracker(
        puma, Contact("d", puma, "link3", [0, 0, 0], [0, 0, 1], 6000.0), capsule, plane, slide=False
    )
    assert isinstance(tracker, CapsuleTracker)
    fid = puma.frame_id("link3")
    for q in _states(puma):
        kin = puma.kinematics(q, np.zeros(puma.nv))
        est = CapsulePlaneEstimator(capsule, plane).estimate(_T(*kin.frame_pose(fid)))
        assert tracker(kin) == pytest.approx(est.distance, abs=1e-12)
        np.testing.assert_allclose(contact.point, est.point_frame, atol=1e-12)
        assert fixed(kin) == pytest.approx(est.distance, abs=1e-12)
    assert fixed.slide is False


def test_the_scenario_builds_its_trackers_with_the_contacts_geometry():
    scn = build_scenario(load_scenario("puma560_three_contacts_moving"), controller="analytic")
    shape = {c.name: scn.robot.info.contact_geometry for c in scn.spec.contacts}
    spec = {c.name: c for c in scn.spec.contacts}
    kinds = {}
    for ch in scn.channels:
        entry = next(
            e for e in shape[ch.contact.name] if e["name"] == spec[ch.contact.name].geometry
        )
        kinds[ch.contact.name] = (entry["shape"], type(ch.tracker))
        assert ch.tracker.slide is ch.slides is spec[ch.contact.name].estimate_point
    assert kinds == {
        "link3": ("capsule", CapsuleTracker),
        "table": ("sphere", SphereTracker),
        "board": ("sphere", SphereTracker),
    }
