"""The per-contact force controller interface, its status value type and contact-loss handling.

One controller runs per force channel (docs/design.md §10). After decoupling (eqs. 11–15) the
channel is the linear plant f̈ = k_s f*, sampled at the servo period T. Every tick the caller passes

- ``f_measured`` [N]: the measured contact force along the normal, docs/design.md §1 (pressing < 0);
- ``f_desired`` [N]: the reference, same sign convention;
- ``velocity`` ϑ = nᵀv [m/s]: the contact point's velocity along the normal, world frame, from the
  encoders (ϑ < 0 moves into the environment);
- optionally ``position`` nᵀp [m]: the contact point's position along the normal, world frame,
  from the encoders (the kinematic contact-loss test; None skips it);
- optionally ``variance`` [N²]: the variance of ``f_measured`` as stated by whatever produced it
  (the contact-force estimator of a six-axis sensor, or a fusion after it); a controller that
  estimates its measurement noise may use it (the AOB with ``noise_source: estimate``), the
  others accept and ignore it;

and gets back f* [m/s²], the commanded ϑ̇_c along the normal (eq. 12–13).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple, Protocol, runtime_checkable

from wbc.errors import ConfigError, InvalidState

__all__ = [
    "ContactLossDesign",
    "ContactMonitor",
    "ForceController",
    "ForceControllerBase",
    "ForceControllerStatus",
    "LossCause",
    "ReadingGuard",
    "ReadingGuardDesign",
    "check_measurement",
    "plausible",
]


class ForceControllerStatus(NamedTuple):
    """What a force channel reports after a tick (an immutable record, built every tick).

    contact_lost: the measured force has stayed on the pulling side of the threshold long enough;
        the channel has frozen its integrator / active state and commands an approach velocity.
    noise_variance: the measurement-noise variance R_k in use [N²] (None for controllers that do
        not estimate it).
    integrator: the integral-action state — PI: the force-error integral ∫e dt [N·s]; AOB: the
        active state p̂ (input-referred disturbance) [m/s²]; None for plain state feedback.
    integrating: False while the integrator is frozen (contact lost or torque limits saturated).
    saturated: the last value given to ``set_saturated``.
    f_star: the last command returned [m/s²] (0 before the first tick).
    force_estimate: the channel's best estimate of the contact force [N]: the observer's f̂ for
        the AOB, the last measurement otherwise (the f̂_c of eq. 11).
    reading_rejected: the reading of this tick was refused (dropout, out of range, frozen, or
        outside the AOB's innovation gate) and not used.
    rejected_readings: readings refused since the last reset.
    loss_cause: why the contact is lost (a :class:`LossCause` value), None in contact.
    losses: contact losses declared since the last reset.
    """

    contact_lost: bool
    noise_variance: float | None
    integrator: float | None
    integrating: bool
    saturated: bool
    f_star: float
    force_estimate: float = 0.0
    reading_rejected: bool = False
    rejected_readings: int = 0
    loss_cause: str | None = None
    losses: int = 0


@runtime_checkable
class ForceController(Protocol):
    """A stateful per-contact force controller; all its state lives in the instance."""

    T: float
    k_s: float

    def update(
        self,
        f_measured: float,
        f_desired: float,
        velocity: float,
        position: float | None = None,
        f_sensor: float | None = None,
        variance: float | None = None,
    ) -> float:
        """Advance one servo tick and return f* [m/s²] (see the module docstring for units).

        A non-finite or implausible ``f_measured`` is a dropout, not an error. ``f_sensor``: the
        raw reading when ``f_measured`` is fused (the contact-loss tests use it), or None.
        ``variance``: the stated variance of ``f_measured`` [N²], or None (not known).
        """
        ...

    def reset(self) -> None:
        """Forget all state; the next ``update`` initialises from its measurement."""
        ...

    def set_saturated(self, saturated: bool) -> None:
        """Tell the controller whether the torque limits clipped the last command (anti-windup).

        Call it after the torque stage of each tick. While True, integral action is frozen, and the
        integration of the tick that led to saturation is undone.
        """
        ...

    @property
    def status(self) -> ForceControllerStatus:
        """Return the status after the last tick."""
        ...


@dataclass(frozen=True)
class ContactLossDesign:
    """How a channel detects a lost contact, re-approaches, re-acquires (docs/design.md §1).

    Two tests declare a loss, whichever fires first:

    - *pulling*: the reading stays on the pulling side of ``threshold`` for ``ticks`` ticks;
    - *kinematic* (needs the contact point's position along the normal, from the encoders): the
      point has moved into the environment, past where it was while the force was built up, by
      more than the extra spring deflection the model expects at the commanded force,
      (|f_d| − |f_anchor|)/k̂_s, plus ``margin``, while the force has not built up, for
      ``kinematic_ticks`` ticks. Built up means that the reading and the mean of the last
      ``filter_ticks`` readings both press at least ``build_fraction`` |f_d|. A wrist sensor
      that also carries another contact's friction keeps the reading of a vanished contact
      below ``threshold``; the kinematics still see it.
    - *deflection* (a fused channel, whose reading comes from the encoders' deflection model
      calibrated by the sensor): the model claims at least ``build_fraction`` |f_d| of press
      while the sensor's mean reading does not, and the sensor reads less press than the model
      by more than ``build_fraction`` |f_d| and ``deflection_sigmas`` standard deviations of
      that difference (its spread learnt in contact) over the mean of ``filter_ticks``
      readings, for ``kinematic_ticks`` ticks. The model's deflection is measured against the
      surface where it was: when the surface has gone, the encoders still show a pressed
      spring, the sensor none, and the point need not move for the loss to show.

    While lost the channel commands an approach along −n at ``approach_speed`` (a velocity loop
    of gain ``approach_gain``, its output within ±``max_accel``, plus the mean command that held
    the contact, which cancels the model's gravity and mass errors). The contact is regained
    when the reading and its mean press harder than the level read while lost (cross-talk) by
    ``regain_fraction`` |f_d|, and harder than ``threshold``. From there the channel's reference
    ramps from the force at re-contact to f_d over ``regain_ramp`` settling times of the
    channel's design, so that the force loop starts without an error to correct at once (a
    step would make it push the landing point on into a stiff surface).

    threshold: [N] (default −0.5 N: a contact force near 0 means no contact).
    ticks: consecutive ticks on the pulling side (default 10, i.e. 20 ms at 500 Hz).
    margin: [m] beyond the expected deflection (default 0.25 mm); None disables the kinematic
        test.
    build_fraction: in (0, 1], the share of the commanded press that counts as built (default 0.5).
    kinematic_ticks: consecutive ticks the kinematic (or deflection) test must hold (default 3).
    deflection_sigmas: the deflection test's bound in standard deviations of the mean
        sensor-minus-model difference (default 4; None disables the test).
    filter_ticks: readings in the mean the tests use (default 5).
    regain_fraction: in [0, 1) (default 0.3).
    approach_speed: v_approach [m/s] > 0 along −n (default 0.02).
    approach_gain: k_v [1/s] of the velocity loop −k_v (ϑ + v_approach) (default 20).
    max_accel: a_max [m/s²], bound on the velocity loop's output (default 2).
    regain_ramp: the reference ramp after re-contact, in the channel's settling times (default
        1; None: the reference steps back to f_d).
    approach_travel: [m] how far past the last known surface the approach goes before it stops
        and holds (default 0.06; None: no limit). Other contacts and tasks may leave the lost
        point only a poorly conditioned way to travel (three contacts: the wrist), so a search
        without end can run a joint away.
    """

    threshold: float = -0.5
    ticks: int = 10
    margin: float | None = 2.5e-4
    build_fraction: float = 0.5
    kinematic_ticks: int = 3
    deflection_sigmas: float | None = 4.0
    filter_ticks: int = 5
    regain_fraction: float = 0.3
    approach_speed: float = 0.02
    approach_gain: float = 20.0
    max_accel: float = 2.0
    approach_travel: float | None = 0.06
    regain_ramp: float | None = 1.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.threshold):
            raise ConfigError(f"must be finite [N], got {self.threshold!r}", field="threshold")
        for name in ("ticks", "kinematic_ticks", "filter_ticks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"must be an integer ≥ 1, got {v!r}", field=name)
        names = ["approach_speed", "approach_gain", "max_accel"]
        optional = ("margin", "approach_travel", "deflection_sigmas", "regain_ramp")
        names += [n for n in optional if getattr(self, n) is not None]
        for name in names:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ConfigError(f"must be a finite number > 0, got {v!r}", field=name)
        if not 0.0 < self.build_fraction <= 1.0:
            raise ConfigError(
                f"must be in (0, 1], got {self.build_fraction!r}", field="build_fraction"
            )
        if not 0.0 <= self.regain_fraction < 1.0:
            raise ConfigError(
                f"must be in [0, 1), got {self.regain_fraction!r}", field="regain_fraction"
            )


#: ticks of the running mean of the reading while lost (the level a re-contact must exceed)
_BASELINE_TICKS = 100

#: ticks of the running mean of the command in contact (the approach's feed-forward)
_FEEDFORWARD_TICKS = 50

#: ticks of the running mean of (sensor − model)² in contact (the deflection test's spread),
#: and the samples it needs before the test may fire
_SPREAD_TICKS = 100
_SPREAD_MIN_SAMPLES = 20

#: ticks of the recent spread, from the differences of consecutive (sensor − model) samples:
#: a contact that starts to slide raises its noise within them, while a step of the mean (a
#: lost contact) adds one difference only
_RECENT_TICKS = 16


class LossCause(StrEnum):
    """Why a contact was declared lost."""

    PULLING = "pulling"  #: the reading went to the pulling side
    KINEMATIC = "kinematic"  #: the point moved past the surface while the force did not build
    DEFLECTION = "deflection"  #: the deflection model claims a press the sensor does not read


class ContactMonitor:
    """Tracks the lost/regained state of a channel (the tests of :class:`ContactLossDesign`).

    ``observe(f_measured, f_desired, position)`` updates the counters; then ``pulling_ticks``
    (consecutive ticks above the threshold, 0 in firm contact), ``lost`` (loss declared),
    ``cause`` (a :class:`LossCause` while lost), ``built`` (the force is built up this tick),
    ``just_lost`` and ``just_regained``
    (transitions on this tick), ``losses`` (count) describe the situation. A tick without a
    usable reading (``f_measured`` None: dropout or rejected) leaves the counters as they are.

    Args:
        design: the tests and the approach; None disables loss handling.
        k_s: the model stiffness k̂_s [N/m] (for the expected deflection).
        settling_ticks: the channel's designed settling time in ticks (the reference ramp after
            re-contact lasts ``design.regain_ramp`` of them); 0: no ramp.
    """

    def __init__(
        self, design: ContactLossDesign | None, k_s: float = math.inf, settling_ticks: int = 0
    ) -> None:
        self.design = design
        self.k_s = float(k_s)
        ramp = 0 if design is None or design.regain_ramp is None else design.regain_ramp
        self.ramp_ticks = max(0, round(ramp * settling_ticks))
        n = design.filter_ticks if design is not None else 1
        self._window: deque[float] = deque(maxlen=n)
        self.reset()

    def reset(self) -> None:
        """Start in contact, with no surface anchor."""
        self.pulling_ticks = 0
        self.kinematic_ticks = 0
        self.deflection_ticks = 0
        self.lost = False
        self.just_lost = False
        self.just_regained = False
        self.cause: LossCause | None = None
        self.built = False  # this tick's mean reading presses at least build_fraction |f_d|
        self.losses = 0
        self.anchor: tuple[float, float] | None = None  # (position [m], force [N]) while built
        self.feedforward = 0.0  # mean command in built-up contact [m/s²]
        self._baseline = 0.0  # mean reading while lost [N]
        self._window.clear()
        self._diff: deque[float] = deque(maxlen=self._window.maxlen)  # sensor − model [N]
        self._spread = 0.0  # running mean of (sensor − model)² in contact [N²]
        self._spread_samples = 0
        self._steps: deque[float] = deque(maxlen=_RECENT_TICKS)  # (Δ(sensor − model))² [N²]
        self._ramp: tuple[float, int] | None = None  # (start force [N], ticks done) after regain

    @property
    def mean_force(self) -> float | None:
        """Mean of the last ``filter_ticks`` usable readings [N] (None before the first)."""
        w = self._window
        return sum(w) / len(w) if w else None

    def observe(
        self,
        f_measured: float | None,
        f_desired: float = 0.0,
        position: float | None = None,
        f_model: float | None = None,
    ) -> None:
        """Update with this tick's reading [N] (None: none usable), reference [N] and position.

        ``position`` [m]: the contact point along the normal, nᵀp (world), from the encoders;
        None skips the kinematic test. ``f_model`` [N]: a fused channel's reading (the
        deflection model calibrated by the sensor, ``f_measured`` then being the sensor's raw
        reading); None skips the deflection test.
        """
        self.just_lost = False
        self.just_regained = False
        self.built = False
        d = self.design
        if d is None or f_measured is None:
            return
        self._window.append(float(f_measured))
        f_mean = sum(self._window) / len(self._window)
        if self.lost:
            regain = d.threshold
            if f_desired < 0.0:  # clearly more than what the sensor read while the contact was off
                regain = min(regain, self._baseline + d.regain_fraction * f_desired)
            self._baseline += (f_measured - self._baseline) / _BASELINE_TICKS
            if f_mean <= regain and f_measured <= regain:
                self.lost = False
                self.cause = None
                self.just_regained = True
                self.pulling_ticks = self.kinematic_ticks = self.deflection_ticks = 0
                self._diff.clear()
                self._steps.clear()
                self._spread_samples = 0  # the fusion restarts: learn the spread again
                self._spread = 0.0
                self.anchor = None if position is None else (position, f_mean)
            return
        if f_measured > d.threshold:
            self.pulling_ticks += 1
        else:
            self.pulling_ticks = 0
        press = d.build_fraction * f_desired
        built = f_desired < 0.0 and f_mean <= press and f_measured <= press
        self.built = built
        if position is not None and d.margin is not None:
            if built or self.anchor is None:
                if built:
                    self.anchor = (position, f_mean)
                self.kinematic_ticks = 0
            else:
                x_a, f_a = self.anchor
                expected = max(0.0, f_a - f_desired) / self.k_s + d.margin
                past = x_a - position  # n points toward the robot: into the surface is −n
                self.kinematic_ticks = self.kinematic_ticks + 1 if past > expected else 0
        if d.deflection_sigmas is not None and f_model is not None and math.isfinite(f_model):
            self._deflection(
                d.deflection_sigmas, float(f_measured), float(f_model), f_mean, f_desired, press
            )
        if self.pulling_ticks >= d.ticks:
            self._declare(LossCause.PULLING)
        elif d.margin is not None and self.kinematic_ticks >= d.kinematic_ticks:
            self._declare(LossCause.KINEMATIC)
        elif self.deflection_ticks >= d.kinematic_ticks:
            self._declare(LossCause.DEFLECTION)

    def _deflection(
        self,
        sigmas: float,
        f_sensor: float,
        f_model: float,
        f_mean: float,
        f_desired: float,
        press: float,
    ) -> None:
        """The deflection test's counter (:class:`ContactLossDesign`), in contact."""
        diff = f_sensor - f_model  # > 0: the sensor reads less press than the model claims
        if self._diff:
            step = diff - self._diff[-1]
            self._steps.append(0.5 * step * step)  # white noise: E[Δ²] = 2σ²
        self._diff.append(diff)
        gap = sum(self._diff) / len(self._diff)
        n = len(self._diff)
        recent = sum(self._steps) / len(self._steps) if self._steps else 0.0
        spread = max(self._spread, recent)
        bound = max(-press, sigmas * math.sqrt(spread / n))
        suspect = (
            f_desired < 0.0
            and self._spread_samples >= _SPREAD_MIN_SAMPLES
            and f_model <= press
            and f_mean > press
            and gap > bound
        )
        if suspect:
            self.deflection_ticks += 1
            return
        self.deflection_ticks = 0
        self._spread_samples += 1
        self._spread += (diff * diff - self._spread) / min(self._spread_samples, _SPREAD_TICKS)

    def _declare(self, cause: LossCause) -> None:
        self.lost = True
        self.just_lost = True
        self.cause = cause
        self.losses += 1
        w = self._window
        self._baseline = min(0.0, sum(w) / len(w)) if w else 0.0

    def start_ramp(self, f_start: float) -> None:
        """Ramp the reference from ``f_start`` [N] (the force at re-contact) to f_d."""
        if self.ramp_ticks > 0 and math.isfinite(f_start):
            self._ramp = (min(float(f_start), 0.0), 0)

    def reference(self, f_desired: float) -> float:
        """The reference to control to this tick [N]: ``f_desired``, or the ramp toward it.

        Call once per tick in contact. The ramp moves linearly from the force at re-contact
        (held between 0 and f_d: a landing that already presses harder than f_d gets f_d) to
        ``f_desired`` over ``ramp_ticks`` ticks.
        """
        if self._ramp is None:
            return f_desired
        start, k = self._ramp
        k += 1
        if k >= self.ramp_ticks or self.lost:
            self._ramp = None
            return f_desired
        self._ramp = (start, k)
        start = max(start, f_desired) if f_desired < 0.0 else min(start, f_desired)
        return start + (f_desired - start) * (k / self.ramp_ticks)

    def record_command(self, f_star: float) -> None:
        """Tell the monitor the command of a tick in contact [m/s²].

        While the force is built up, its running mean (≈ ``_FEEDFORWARD_TICKS`` ticks) is the
        command that holds the contact still: it cancels the input disturbance (gravity and mass
        errors of the model), so the approach after a loss adds it.
        """
        if self.built and math.isfinite(f_star):
            self.feedforward += (f_star - self.feedforward) / _FEEDFORWARD_TICKS

    def approach_command(self, velocity: float, position: float | None = None) -> float:
        """f* = sat(−k_v (ϑ + v_approach), ±a_max) + the in-contact mean command [m/s²].

        ϑ = ``velocity`` [m/s]. The saturated part is the velocity loop toward the surface, the
        other the disturbance cancellation learnt in contact (:meth:`record_command`). Once the
        point (``position`` [m] along n) is ``approach_travel`` past where the surface was, the
        loop holds it still instead (v_approach = 0).
        """
        d = self.design
        if d is None:  # pragma: no cover - only called when a loss was declared
            return 0.0
        speed = d.approach_speed
        travel = d.approach_travel
        if travel is not None and position is not None and self.anchor is not None:
            speed = 0.0 if self.anchor[0] - position >= travel else speed
        f = -d.approach_gain * (velocity + speed)
        return max(-d.max_accel, min(d.max_accel, f)) + self.feedforward


@dataclass(frozen=True)
class ReadingGuardDesign:
    """Which force readings a channel refuses (a refused reading is treated as a dropout).

    max_abs: [N] readings beyond ±max_abs cannot come from the contact (the sensor's range;
        default 1000 N): a spike, a broken cable. Non-finite readings are always refused.
    stuck_ticks: this many bit-identical readings in a row mean a frozen sensor (a live sensor
        has noise); refused until the reading changes (default None: not checked, since a
        noise-free simulated sensor repeats itself at rest).
    """

    max_abs: float = 1000.0
    stuck_ticks: int | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.max_abs, int | float) and self.max_abs > 0.0):
            raise ConfigError(f"must be a force > 0 [N], got {self.max_abs!r}", field="max_abs")
        st = self.stuck_ticks
        if st is not None and (isinstance(st, bool) or not isinstance(st, int) or st < 2):
            raise ConfigError(f"must be an integer ≥ 2 or None, got {st!r}", field="stuck_ticks")


class ReadingGuard:
    """Accepts or refuses each reading (:class:`ReadingGuardDesign`) and counts the refusals.

    After :meth:`check`: ``rejected`` (this tick), ``rejected_count`` (since reset), ``last_good``
    (the last accepted reading [N], None before the first).
    """

    def __init__(self, design: ReadingGuardDesign | None) -> None:
        self.design = design or ReadingGuardDesign()
        self.reset()

    def reset(self) -> None:
        """Forget the history."""
        self.rejected = False
        self.rejected_count = 0
        self.last_good: float | None = None
        self._previous: float | None = None
        self._repeats = 0

    def check(self, f_measured: float) -> float | None:
        """The reading if usable, else None (and ``rejected`` set)."""
        f = float(f_measured)
        ok = math.isfinite(f) and abs(f) <= self.design.max_abs
        st = self.design.stuck_ticks
        if st is not None and ok:
            self._repeats = self._repeats + 1 if f == self._previous else 1
            self._previous = f
            ok = self._repeats < st
        self.rejected = not ok
        if ok:
            self.last_good = f
            return f
        self.rejected_count += 1
        return None


def plausible(f_sensor: float, max_abs: float = 1000.0) -> float | None:
    """The reading [N] if finite and within ±``max_abs``, else None."""
    f = float(f_sensor)
    return f if math.isfinite(f) and abs(f) <= max_abs else None


def check_measurement(f_desired: float, velocity: float, position: float | None = None) -> None:
    """Raise InvalidState when a per-tick input from the controller side is NaN or infinite.

    The force reading is not checked here: a bad reading is a sensor fault, which the channel's
    :class:`ReadingGuard` handles as a dropout.
    """
    if not (
        math.isfinite(f_desired)
        and math.isfinite(velocity)
        and (position is None or math.isfinite(position))
    ):
        raise InvalidState(
            "force controller inputs must be finite: "
            f"f_desired={f_desired!r} [N], velocity={velocity!r} [m/s], position={position!r} [m]"
        )


class _ChannelDesign(Protocol):
    """What every force controller's design carries besides its own gains."""

    @property
    def t_s(self) -> float: ...

    @property
    def contact_loss(self) -> ContactLossDesign | None: ...

    @property
    def reading_guard(self) -> ReadingGuardDesign: ...


class ForceControllerBase:
    """The part every force controller shares: inputs checked, reading guarded, loss monitored.

    A subclass builds its gains, calls ``super().__init__`` and then :meth:`reset`; its ``update``
    starts with :meth:`_observe` (which checks the inputs, passes the reading through the
    :class:`ReadingGuard` and the :class:`ContactMonitor`) and its ``status`` with
    :meth:`_status`. Attributes: ``design``, ``T`` [s], ``k_s`` [N/m].

    Raises:
        ConfigError: ``T`` or ``k_s`` not a finite number > 0.
    """

    def __init__(self, design: _ChannelDesign, T: float, k_s: float) -> None:
        if not (math.isfinite(T) and T > 0.0):
            raise ConfigError(f"must be a servo period > 0 [s], got {T!r}", field="T")
        if not (math.isfinite(k_s) and k_s > 0.0):
            raise ConfigError(f"must be a stiffness > 0 [N/m], got {k_s!r}", field="k_s")
        self.T = float(T)
        self.k_s = float(k_s)
        self._monitor = ContactMonitor(
            design.contact_loss, self.k_s, settling_ticks=round(design.t_s / self.T)
        )
        self._guard = ReadingGuard(design.reading_guard)

    def reset(self) -> None:
        """Clear the flags, the last command and reading, the monitor and the guard."""
        self._saturated = False
        self._f_star = 0.0
        self._f_measured = 0.0
        self._monitor.reset()
        self._guard.reset()

    def set_saturated(self, saturated: bool) -> None:
        """Record whether the torque limits saturate this tick."""
        self._saturated = bool(saturated)

    def _observe(
        self,
        f_measured: float,
        f_desired: float,
        velocity: float,
        position: float | None,
        f_sensor: float | None,
    ) -> float | None:
        """The tick's opening: the accepted reading [N], or None when the guard refuses it.

        Checks the controller-side inputs, keeps the accepted reading as ``_f_measured`` and
        lets the contact monitor see it (the raw ``f_sensor`` instead when the reading is a
        fused one).

        Raises:
            InvalidState: ``f_desired``, ``velocity`` or ``position`` not finite.
        """
        isfinite = math.isfinite
        if not (
            isfinite(f_desired) and isfinite(velocity) and (position is None or isfinite(position))
        ):
            check_measurement(f_desired, velocity, position)  # raises, naming the inputs
        f = self._guard.check(f_measured)
        if f is not None:
            self._f_measured = f
        if f_sensor is None:
            self._monitor.observe(f, f_desired, position, None)
        else:  # the raw reading for the loss tests, plausible() inline
            raw = float(f_sensor)
            ok = isfinite(raw) and abs(raw) <= 1000.0
            self._monitor.observe(raw if ok else None, f_desired, position, f)
        return f

    def _status(
        self,
        *,
        noise_variance: float | None,
        integrator: float | None,
        integrating: bool,
        force_estimate: float,
        reading_rejected: bool,
        rejected_readings: int,
    ) -> ForceControllerStatus:
        """The status after the last tick, with the monitor's and the flags' part filled in."""
        mon = self._monitor
        cause = mon.cause
        return ForceControllerStatus(
            mon.lost,
            noise_variance,
            integrator,
            integrating,
            self._saturated,
            self._f_star,
            force_estimate,
            reading_rejected,
            rejected_readings,
            None if cause is None else cause.value,
            mon.losses,
        )
