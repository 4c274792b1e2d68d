"""Reference signals: values against closed forms, derivatives against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.errors import ConfigError
from wbc.signals import Constant, Ramp, Sequence, Signal, Sine, Square, Step, as_signal, sample


def fd(f, t, h=1e-6):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_paper_force_references():
    press = Step(time=1.0, initial=0.0, final=-10.0)
    assert press.value(0.999) == 0.0
    assert press.value(1.0) == -10.0
    assert press.derivative(1.0) == 0.0
    sq = Square(first=-5.0, second=-15.0, period=4.0)
    assert [sq.value(t) for t in (0.0, 1.9, 2.0, 3.9, 4.0, 6.5)] == [-5, -5, -15, -15, -5, -15]
    assert sq.second_derivative(2.0) == 0.0
    fifteen = Step(0.5, -5.0, -15.0)
    seq = Sequence(((0.0, -5.0), (2.0, fifteen), (4.0, Square(-5.0, -15.0, 2.0))))
    assert seq.value(1.0) == -5.0
    assert seq.value(2.4) == -5.0
    assert seq.value(2.5) == -15.0  # local time: the step is at 2 + 0.5 s
    assert seq.value(4.5) == -5.0
    assert seq.value(5.5) == -15.0


def test_square_duty_and_start():
    sq = Square(first=1.0, second=2.0, period=1.0, duty=0.25, t_start=3.0)
    assert sq.value(-10.0) == 1.0
    assert sq.value(3.2) == 1.0
    assert sq.value(3.3) == 2.0
    assert sq.value(4.1) == 1.0


@settings(max_examples=50, deadline=None)
@given(
    a=st.floats(-5, 5),
    f=st.floats(0.05, 5),
    off=st.floats(-3, 3),
    ph=st.floats(-3, 3),
    t=st.floats(0.01, 10),
)
def test_sine_derivatives_match_finite_differences(a, f, off, ph, t):
    s = Sine(amplitude=a, frequency=f, offset=off, phase=ph)
    assert s.value(t) == pytest.approx(off + a * math.sin(2 * math.pi * f * t + ph), abs=1e-12)
    w = 2 * math.pi * f
    assert s.derivative(t) == pytest.approx(fd(s.value, t), abs=1e-6 * (1 + abs(a) * w))
    assert s.second_derivative(t) == pytest.approx(
        fd(s.derivative, t), abs=1e-5 * (1 + abs(a) * w * w)
    )


def test_sine_before_start_is_held():
    s = Sine(amplitude=2.0, frequency=1.0, offset=1.0, phase=0.5, t_start=1.0)
    assert s.value(0.0) == pytest.approx(1.0 + 2.0 * math.sin(0.5))
    assert s.value(1.0) == pytest.approx(s.value(0.0))  # continuous at the start
    assert s.derivative(0.5) == 0.0
    assert s.derivative(1.0) == pytest.approx(2.0 * 2 * math.pi * math.cos(0.5))


def test_ramp():
    r = Ramp(initial=0.0, final=-10.0, t_start=1.0, t_end=3.0)
    assert r.slope == -5.0
    assert [r.value(t) for t in (0.0, 1.0, 2.0, 3.0, 9.0)] == [0.0, 0.0, -5.0, -10.0, -10.0]
    for t in (1.5, 2.0, 2.9):
        assert r.derivative(t) == pytest.approx(fd(r.value, t))
    assert r.derivative(0.5) == 0.0
    assert r.derivative(3.5) == 0.0
    assert r.second_derivative(2.0) == 0.0


def test_sequence_derivatives_follow_the_active_segment():
    sine = Sine(amplitude=1.0, frequency=0.5)
    seq = Sequence(((1.0, sine), (3.0, Constant(2.0))))
    assert seq.value(0.0) == sine.value(0.0)
    assert seq.derivative(0.5) == 0.0  # held before the first segment
    assert seq.derivative(1.7) == pytest.approx(sine.derivative(0.7))
    assert seq.second_derivative(1.7) == pytest.approx(sine.second_derivative(0.7))
    assert seq.derivative(3.5) == 0.0
    assert seq.value(3.5) == 2.0


def test_signals_satisfy_protocol_and_sample():
    for s in (
        Constant(1.0),
        Step(0.0, 0.0, 1.0),
        Square(0.0, 1.0, 1.0),
        Sine(1.0, 1.0),
        Ramp(0.0, 1.0, 0.0, 1.0),
        Sequence(((0.0, 1.0),)),
    ):
        assert isinstance(s, Signal)
    t = np.linspace(0, 2, 5)
    np.testing.assert_allclose(sample(Ramp(0.0, 2.0, 0.0, 2.0), t), t)
    assert as_signal(3).value(7.0) == 3.0
    sine = Sine(1.0, 1.0)
    assert as_signal(sine) is sine


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: Square(0.0, 1.0, period=0.0), "period"),
        (lambda: Square(0.0, 1.0, period=1.0, duty=1.0), "duty"),
        (lambda: Sine(1.0, frequency=-1.0), "frequency"),
        (lambda: Ramp(0.0, 1.0, t_start=2.0, t_end=1.0), "t_end"),
        (lambda: Step(float("nan"), 0.0, 1.0), "time"),
        (lambda: Constant("a"), "level"),  # type: ignore[arg-type]
        (lambda: Sequence(()), "segments"),
        (lambda: Sequence(((1.0, 0.0), (1.0, 2.0))), "segments[1].t_start"),
        (lambda: Sequence(((0.0, "x"),)), "signal"),
        (lambda: Sequence((5.0,)), "segments[0]"),
    ],
)
def test_validation_names_the_field(make, field):
    with pytest.raises(ConfigError) as err:
        make()
    assert err.value.field == field
