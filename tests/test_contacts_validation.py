"""Contact settings, contact slides and robot states out of range fail with our exceptions."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.contacts import Contact, ContactType
from wbc.errors import ConfigError, InvalidState
from wbc.problem import stack_contacts
from wbc.robots import load


@pytest.fixture(scope="module")
def puma():
    return load("puma560")


def _contact(robot, **kw):
    args = dict(point=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], stiffness=6000.0)
    ctor = {k: kw.pop(k) for k in list(kw) if k in args}
    args.update(ctor)
    return Contact("c", robot, "table_tip", args["point"], args["normal"], args["stiffness"], **kw)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"stiffness": np.nan}, "stiffness"),
        ({"stiffness": -5.0}, "stiffness"),
        ({"stiffness": 0.0}, "stiffness"),
        ({"stiffness": np.inf}, "stiffness"),
        ({"stiffness": "stiff"}, "stiffness"),
        ({"moment_stiffness": np.nan}, "moment_stiffness"),
        ({"moment_stiffness": -5.0}, "moment_stiffness"),
        ({"moment_stiffness": 0.0}, "moment_stiffness"),
        ({"priority": -1}, "priority"),
        ({"priority": 1.5}, "priority"),
        ({"normal": [0.0, 0.0, 0.0]}, "normal"),
        ({"normal": [np.nan, 0.0, 1.0]}, "normal"),
        ({"normal": [0.0, 1.0]}, "normal"),
        ({"point": [np.inf, 0.0, 0.0]}, "point"),
        ({"point": [1e6, 0.0, 0.0]}, "point"),
        ({"point": "here"}, "point"),
        ({"type": "point"}, "type"),
        ({"type": ContactType.LINE}, "moment_axes"),
        ({"type": ContactType.LINE, "moment_axes": [[0.0, 0.0, 0.0]]}, "moment_axes"),
        ({"type": ContactType.PLANE, "moment_axes": [[1.0, 0.0, 0.0]]}, "moment_axes"),
    ],
)
def test_contact_rejects_bad_settings_naming_the_field(puma, kw, field):
    with pytest.raises(ConfigError) as info:
        _contact(puma, **kw)
    assert info.value.field == field
    assert field in str(info.value)


def test_contact_settings_stay_validated_after_construction(puma):
    c = _contact(puma, type=ContactType.PLANE, moment_stiffness=20.0)
    assert c.moment_stiffness == 20.0
    for name, bad in (("stiffness", np.nan), ("moment_stiffness", -5.0), ("priority", -2)):
        with pytest.raises(ConfigError, match=name):
            setattr(c, name, bad)
    with pytest.raises(ValueError, match="read-only"):
        c.point[0] = 1.0
    # a changed stiffness reaches the stacked rows
    kin = puma.kinematics(puma.pose("three_contacts"), np.zeros(puma.nv))
    c.stiffness = 1234.0
    assert stack_contacts([c], kin).stiffness.tolist() == [1234.0, 20.0, 20.0]
    c.priority = 3
    assert stack_contacts([c], kin).priority.tolist() == [3, 3, 3]


def test_moment_stiffness_defaults_to_stiffness(puma):
    c = _contact(puma, type=ContactType.PLANE)
    assert c.moment_stiffness == c.stiffness == 6000.0


@pytest.mark.parametrize(
    ("point", "normal"),
    [
        ([np.nan, 0.0, 0.0], None),
        ([0.0, np.inf, 0.0], None),
        ([2e3, 0.0, 0.0], None),
        ([0.0, 0.0], None),
        ([0.0, 0.0, 0.0], [np.nan, 0.0, 1.0]),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 2.0]),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ],
)
def test_slide_rejects_bad_points_with_invalid_state(puma, point, normal):
    c = _contact(puma, type=ContactType.PLANE)
    before = (c.point.copy(), c.normal.copy(), c.moment_axes.copy())
    with pytest.raises(InvalidState, match="contact 'c'"):
        c.slide(np.array(point), None if normal is None else np.array(normal))
    np.testing.assert_array_equal(c.point, before[0])
    np.testing.assert_array_equal(c.normal, before[1])
    np.testing.assert_array_equal(c.moment_axes, before[2])


def test_slide_moves_the_rows(puma):
    c = _contact(puma, type=ContactType.PLANE)
    kin = puma.kinematics(puma.pose("three_contacts"), np.ones(puma.nv) * 0.1)
    n = np.array([0.0, 0.6, 0.8])
    c.slide(np.array([0.01, 0.0, 0.02]), n)
    moved = Contact(
        "d", puma, "table_tip", [0.01, 0.0, 0.02], n, 6000.0, type=ContactType.PLANE
    ).rows(kin)
    r = c.rows(kin)
    np.testing.assert_array_equal(r.J, moved.J)
    np.testing.assert_array_equal(r.drift, moved.drift)
    np.testing.assert_allclose(c.moment_axes @ n, 0.0, atol=1e-15)


@pytest.mark.parametrize(
    ("iq", "q_value", "iv", "v_value", "pattern"),
    [
        (None, None, 2, 1e100, r"out of range .* v indices \[2\] \(joints joint3\)"),
        (None, None, 0, -2e4, r"out of range .* v indices \[0\] \(joints joint1\)"),
        (4, 1e100, None, None, r"out of range .* q indices \[4\].*\(joints joint5\)"),
        (1, np.nan, None, None, r"NaN/inf at q indices \[1\].*\(joints joint2\)"),
        (None, None, 5, np.inf, r"NaN/inf at .* v indices \[5\] \(joints joint6\)"),
    ],
)
def test_kinematics_rejects_absurd_states_naming_the_joint(puma, iq, q_value, iv, v_value, pattern):
    q = puma.pose("three_contacts")
    v = np.zeros(puma.nv)
    if iq is not None:
        q[iq] = q_value
    if iv is not None:
        v[iv] = v_value
    with pytest.raises(InvalidState, match=pattern):
        puma.kinematics(q, v)


def test_kinematics_accepts_large_sane_states(puma):
    q = puma.pose("three_contacts")
    v = np.full(puma.nv, 0.9e4)  # every coordinate just under the bound
    kin = puma.kinematics(q, v)
    assert np.all(np.isfinite(kin.b))


def test_floating_base_coordinates_are_named():
    talos = load("talos", visuals=False)
    q = talos.configuration({})
    v = np.zeros(talos.nv)
    v[4] = 1e100
    with pytest.raises(InvalidState, match=r"root_joint\[4\]"):
        talos.kinematics(q, v)
