"""The closed loop: plant → sensors → force controllers → whole-body controller → torques → plant.

One tick at the control rate (docs/design.md §11): read the encoders and force sensors, compute the
kinematics snapshot once, re-estimate sliding contact points, run each contact's force controller
(f* from measured and desired force and the normal velocity ϑ), stack the problem, solve it,
clip the torques at the limits (telling the force controllers, for anti-windup), log, and hold the
torques over the plant's physics substeps.
"""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from wbc._threads import single_threaded_blas
from wbc.config import MAX_DURATION_S
from wbc.controllers.base import ControlOutput, WholeBodyController
from wbc.controllers.floating import SupportSet
from wbc.errors import ConfigError, WbcError
from wbc.force_control import ForceControllerStatus
from wbc.force_control.fusion import SlipDirection
from wbc.log import RunLog, center_of_pressure
from wbc.model import Kinematics, RobotModel, point_state
from wbc.plant import Plant, PlantState
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.scenario import Scenario
from wbc.supports import Support

Array = NDArray[np.float64]

#: RunLog.loss_cause codes of ForceControllerStatus.loss_cause
_LOSS_CODES = {None: 0, "pulling": 1, "kinematic": 2, "deflection": 3}

ProgressFn = Callable[[int, int], None]

#: Largest run log held in memory [bytes] (n_ticks × the bytes of one tick's row).
LOG_BUDGET_BYTES = 1 << 30

#: ``log.meta["aborted"]`` of a run stopped by a stop request (SIGINT, SIGTERM, Ctrl-C).
INTERRUPTED = "interrupted"

#: Failures inside the loop that stop a run with its partial results instead of losing it: the
#: library's own errors and any arithmetic failure (an overflow on a huge sensor spike, a
#: singular matrix, a non-finite value numpy or scipy refuses).
_ABORTS = (WbcError, ArithmeticError, np.linalg.LinAlgError, ValueError)


#: A floating-base run stops when the base height falls below this fraction of its start
#: (the scenario's ``fall_fraction`` overrides it). A standing humanoid's pelvis never sinks 40 %
#: while it keeps its balance; a falling one passes the mark a few tenths of a second after the
#: fall starts, long before it lies on the floor.
FALL_FRACTION = 0.6


# What the loop uses of a whole-body controller beyond WholeBodyController.solve, each optional:


@runtime_checkable
class Resettable(Protocol):
    """A controller that keeps state between ticks (a QP's warm start, held support poses)."""

    def reset(self) -> None:
        """Forget what an earlier run left; called at the start of every run."""
        ...


@runtime_checkable
class Named(Protocol):
    """A controller with a name for the log (otherwise its class name is logged)."""

    name: str


@runtime_checkable
class WithSupports(Protocol):
    """A floating-base controller that plans support wrenches (the log's planned wrenches)."""

    @property
    def supports(self) -> Sequence[Support]:
        """The rigid supports, in the order of a sequence of ``support_wrenches``."""
        ...


@runtime_checkable
class _SwitchedSupports(Protocol):
    """A controller whose supports' normal-force bounds follow a contact schedule."""

    support_set: SupportSet


class BaseFell(WbcError):
    """The floating base fell: its height went below the fall fraction of its start."""


@dataclass(frozen=True)
class _LoggedSupport:
    """A sole of the plant whose wrench the log carries: its frame and its corner contacts."""

    name: str
    frame: str
    frame_id: int
    geometries: frozenset[str]


def plant_supports(robot: RobotModel, plant: Plant) -> list[_LoggedSupport]:
    """The robot's ``sole`` contact geometries that the plant simulates (any corner paired).

    A sole of robot.yaml becomes the plant's point contacts ``<name>_<i>``
    (:func:`wbc.plant.expand_robot_info`); their forces sum to the support's wrench.
    """
    simulated = {g for g, _ in plant.pairs}
    out = []
    for entry in robot.info.contact_geometry:
        if entry.get("shape") != "sole":
            continue
        corners = frozenset(f"{entry['name']}_{i}" for i in range(len(entry.get("corners", ()))))
        if corners & simulated:
            frame = str(entry["frame"])
            out.append(_LoggedSupport(str(entry["name"]), frame, robot.frame_id(frame), corners))
    return out


class _StopRequested(Exception):
    """Raised after a tick when ``stop()`` says so; ends the loop like an abort."""


def _checking_stop(
    on_tick: Callable[[RunLog, int], None] | None, stop: Callable[[], bool] | None
) -> Callable[[RunLog, int], None] | None:
    """``on_tick`` followed by the stop check (the tick is complete and logged by then)."""
    if stop is None:
        return on_tick

    def after_tick(log: RunLog, k: int) -> None:
        if on_tick is not None:
            on_tick(log, k)
        if stop():
            raise _StopRequested

    return after_tick


#: [1/s] a parked (released) contact's command along its normal: ϑ̇* = −PARK_DAMPING ϑ
PARK_DAMPING = 20.0


def _release_threshold(channel: Any) -> float:
    """The reading [N] above which a released channel is parked: twice its loss threshold.

    A released contact is force-controlled toward zero until its reading rises above this level,
    then parked (its force controller left alone, the contact held still along the normal). Twice
    the loss threshold (−1 N by default): the reading stays clear of the loss test, which would
    take a light touch for a lost contact and start an approach, and an engage starts there.
    """
    design = getattr(channel.force_controller, "design", None)
    loss = getattr(design, "contact_loss", None)
    return 2.0 * float(loss.threshold) if loss is not None else -1.0


def _dot3(a: list[float], b: list[float]) -> float:
    """The dot product of two 3-vectors given as lists: the sum, term by term, of ``a @ b``."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class _Recorder:
    """Writes tick ``k`` of a run log: its arrays and the channels' parts are looked up once.

    Args:
        log: the preallocated log of the run.
        plant: the plant whose truth (true normal forces, noise-free readings) is logged.
        channels: the force channels, in the log's column order.

    """

    def __init__(self, log: RunLog, plant: Plant, channels: Sequence[Any]) -> None:
        self.plant = plant
        self.fusions = [ch.fusion for ch in channels]
        self.contacts = [ch.contact for ch in channels]
        self.columns = {name: j for j, name in enumerate(log.level_names)}
        self.log = log

    def __call__(
        self,
        k: int,
        t: float,
        q: Array,
        v: Array,
        tau: Array,
        out: ControlOutput,
        f_sensor: Array,
        f_used: Array,
        f_des: Array,
        f_star: Array,
        rejected: NDArray[np.bool_],
        points: list[Array],
    ) -> None:
        """The tick's state, torques, forces, contact geometry and the controller's diagnostics.

        ``f_sensor``: the raw readings; ``f_used``: the readings as the channels used them.
        """
        log, plant = self.log, self.plant
        log.t[k] = t
        log.q[k] = q
        log.v[k] = v
        log.tau[k] = tau
        log.tau_requested[k] = out.tau
        log.f_sensor[k] = f_sensor
        log.f_measured[k] = f_used
        log.f_desired[k] = f_des
        log.f_star[k] = f_star
        log.reading_rejected[k] = rejected
        log.f_true[k] = plant.true_channel_forces()
        log.f_reading[k] = plant.true_sensor_readings()
        if points:  # a run without force channels has no contact point
            log.contact_points[k] = points
            log.contact_normals[k] = [c.normal for c in self.contacts]
        ranks = out.ranks
        if ranks:
            r0 = ranks[0]
            log.rank_contact[k] = r0.rank
            log.sigma_min_contact[k] = r0.sigma_min
            if len(ranks) > 1:
                log.rank_motion[k] = ranks[1].rank
            log.rank_event[k] = out.rank_event
        else:
            log.sigma_min_contact[k] = np.inf
        if out.levels:
            row, columns = log.level_residuals[k], self.columns
            for level in out.levels:
                j = columns.get(level.name)
                if j is not None:
                    row[j] = level.residual

    def statuses(self, k: int, statuses: list[ForceControllerStatus]) -> None:
        """The force controllers' noise estimates and contact-loss states of tick ``k``.

        The noise variance is the sensor's noise around the fused model where a channel fuses
        (Fig. 8), else the force controller's estimate, NaN when it has none.
        """
        if not statuses:
            return
        log = self.log
        log.noise_variance[k] = [
            fusion.noise_variance
            if fusion is not None
            else (math.nan if status.noise_variance is None else status.noise_variance)
            for fusion, status in zip(self.fusions, statuses, strict=True)
        ]
        log.contact_lost[k] = [status.contact_lost for status in statuses]
        log.loss_cause[k] = [_LOSS_CODES.get(status.loss_cause, 0) for status in statuses]

    def motion(self, k: int, error: Array) -> None:
        """The motion tasks' errors of tick ``k``."""
        self.log.motion_error[k] = error


class Simulation:
    """Runs a built :class:`wbc.scenario.Scenario` and records a :class:`RunLog`.

    Args:
        scenario: the built scenario (its plant is reset to q0 by :meth:`run`).

    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.robot = scenario.robot
        self.plant: Plant = scenario.plant
        self.controller: WholeBodyController = scenario.controller
        self._planned_supports: list[Support] = []  # set by run()
        self.channels = scenario.channels
        self.contacts = [ch.contact for ch in scenario.channels]
        self.tasks = scenario.tasks
        self.T = 1.0 / scenario.spec.control_rate
        limits = np.asarray(self.robot.torque_limits, dtype=float)
        self.tau_max = limits
        self._tau_min = -limits
        self.use_estimate = scenario.spec.controller.force_feedforward == "estimate"
        self.groups = scenario.wrench_groups  # six-axis sensors resolved into contact forces
        self.compensate_friction = scenario.spec.controller.friction_compensation
        self.fused = [i for i, ch in enumerate(self.channels) if ch.fusion is not None]
        fused = self.fused  # the log's columns of the fused channels: a slice when contiguous
        contiguous = fused == list(range(fused[0], fused[0] + len(fused))) if fused else False
        self._fused_cols = slice(fused[0], fused[-1] + 1) if contiguous else fused
        self._open_events: dict[str, dict] = {}  # channel → its contact loss not yet regained
        # each channel's reading's stated variance [N²] this tick (a six-axis estimator's, then
        # its fusion's), None where nothing states one
        self._variance: list[float | None] = [None] * len(self.channels)
        self.supports = plant_supports(self.robot, self.plant)
        fraction = getattr(scenario.spec, "fall_fraction", None)
        self.fall_fraction = FALL_FRACTION if fraction is None else float(fraction)
        self._slip = {  # friction direction of every contact a sensor mate needs
            j: SlipDirection(
                next(ch.fusion.design.presliding for ch in self.channels if j in ch.mates)
            )
            for j in sorted({j for ch in self.channels for j in ch.mates})
        }

    @single_threaded_blas
    def run(
        self,
        duration: float | None = None,
        *,
        progress: ProgressFn | None = None,
        on_tick: Callable[[RunLog, int], None] | None = None,
        stop: Callable[[], bool] | None = None,
    ) -> RunLog:
        """Simulate ``duration`` [s] (default: the scenario's) and return the log.

        A failure mid-run (an unstable plant, a solver error, an overflow or any other arithmetic
        failure) stops the run: the ticks done so far are returned, with the reason in
        ``log.meta["aborted"]``, so no result is lost. So does a stop request: ``stop()`` is asked
        after every complete tick, and a ``KeyboardInterrupt`` inside the loop ends it the same
        way; both give ``log.meta["aborted"] == "interrupted"``.

        Args:
            duration: simulated time [s].
            progress: called as progress(tick, n_ticks) every ~1 % of the run.
            on_tick: called as on_tick(log, tick) after each tick is logged (live viewers).
            stop: asked after each tick; True ends the run there (e.g. a signal was received).

        Raises:
            ConfigError: ``duration`` out of range, or its log over LOG_BUDGET_BYTES.

        """
        spec = self.scenario.spec
        duration = spec.duration if duration is None else duration
        n = self.ticks(duration)
        duration = float(duration)
        on_tick = _checking_stop(on_tick, stop)
        robot, plant = self.robot, self.plant
        reading = plant.reset(PlantState.initial(self.scenario.q0))
        ctrl = self.controller
        if isinstance(ctrl, Resettable):  # no warm start carried over between runs
            ctrl.reset()
        # the controller's supports, in the order of a sequence of planned support wrenches
        self._planned_supports = list(ctrl.supports) if isinstance(ctrl, WithSupports) else []
        kin0 = robot.kinematics(reading.q, reading.v)
        for ch in self.channels:
            ch.force_controller.reset()
            if ch.fusion is not None:
                ch.fusion.reset()
            if ch.slides:
                ch.tracker(kin0)
        for slip in self._slip.values():
            slip.reset()
        for group in self.groups:
            group.estimator.reset()
        self._open_events = {}
        self._variance = [None] * len(self.channels)
        for task in self.tasks:
            task.reset(kin0)
        probe = stack_tasks(self.tasks, kin0, 0.0)
        channels = stack_contacts(self.contacts, kin0).channels
        level_names = ("contact", "motion", "effort")
        log = RunLog.allocate(
            n,
            nq=robot.nq,
            nv=robot.nv,
            nu=robot.nu,
            channels=channels,
            motion_names=probe.names,
            level_names=level_names,
            meta=self._meta(duration),
            supports=tuple(s.name for s in self.supports),
        )
        z_fall = None
        if robot.floating_base:  # the base height under which the run counts as a fall
            z_fall = self.fall_fraction * float(reading.q[2])
            log.meta["fall_height_m"] = z_fall
            log.meta["fall_fraction"] = self.fall_fraction
        m = len(channels)
        f_star = np.zeros(m)
        f_des = np.zeros(m)
        f_hat = np.zeros(m)
        f_used = np.zeros(m)  # the readings as used: refused ones replaced by the estimate
        rejected = np.zeros(m, dtype=bool)
        shift = [0.0] * m  # per channel: how far its surface was found from the model's [m]
        events: list[dict] = []  # contact losses and re-acquisitions
        statuses: list[ForceControllerStatus] = [ch.force_controller.status for ch in self.channels]
        # contact switches: each channel's engagement scales its reference; switched supports'
        # normal-force bounds go to the controller (wbc.schedule)
        sched = self.scenario.schedule
        switched_ch: list[tuple[int, str]] = []
        switched_sup: list[str] = []
        switching: _SwitchedSupports | None = None  # the controller, when supports switch
        if sched is not None:
            names = set(sched.names)
            switched_ch = [
                (i, ch.contact.name)
                for i, ch in enumerate(self.channels)
                if ch.contact.name in names
            ]
            switched_sup = [s.name for s in self.scenario.supports if s.name in names]
            if switched_sup:
                if not isinstance(self.controller, _SwitchedSupports):
                    raise ConfigError(
                        f"the {self._controller_name()} controller cannot switch supports "
                        f"{switched_sup}: use the hqp controller",
                        field="controller.type",
                    )
                switching = self.controller
            log.meta["switch_times_s"] = sched.times()
            log.meta["switch_ramps_s"] = sched.intervals()
        level = [1.0] * m
        parked = [False] * m  # a released channel whose force has gone: its controller waits
        f_from = [0.0] * m  # [N] the force an engage ramps from (the reading when it began)
        release_at = [_release_threshold(ch) for ch in self.channels]  # [N]
        if sched is not None:
            for i, name in switched_ch:
                parked[i] = sched.level(name, 0.0) == 0.0
        step_every = max(1, n // 100)
        # what every tick reads of the channels, looked up once (the loop's own work stays lean)
        contacts = self.contacts
        trackers = [ch.tracker for ch in self.channels]
        force_controllers = [ch.force_controller for ch in self.channels]
        T, tau_min, tau_max = self.T, self._tau_min, self.tau_max
        record = _Recorder(log, self.plant, self.channels)
        wall0 = time.perf_counter()
        done = 0
        try:
            for k in range(n):
                t = k * T
                q, v = reading.q, reading.v
                f_meas = plant.measured_forces()
                t0 = time.perf_counter()
                kin = robot.kinematics(q, v)
                gaps = [None if tr is None else tr(kin) for tr in trackers]
                space = stack_contacts(contacts, kin)
                meas, vel = f_meas.tolist(), space.velocity.tolist()
                # the contact points (re-estimated by the trackers) along their normals: where
                # the kinematics put each contact, for the loss test
                points = [c.world_point(kin) for c in contacts]
                pos = [
                    _dot3(c.normal.tolist(), p.tolist())
                    for c, p in zip(contacts, points, strict=True)
                ]
                # the contact geometry's gap to where each surface was last touched; a lost
                # contact is off its surface: no spring force in a fusion's model, none for mates
                rel = [None if g is None else g - shift[i] for i, g in enumerate(gaps)]
                for i, g in enumerate(rel):
                    if g is not None:
                        gaps[i] = max(g, 0.0) if statuses[i].contact_lost else g
                raw = f_meas.tolist()
                tau_known = None
                if self.groups:  # each contact's own normal force instead of the sensor's sum
                    tau_known = self._resolve_contacts(kin, points, meas, raw, vel, gaps)
                if self.fused:
                    meas = self._fuse(kin, meas, vel, gaps)
                    log.f_fused[k, self._fused_cols] = [meas[i] for i in self.fused]
                if sched is not None:
                    for i, name in switched_ch:
                        level[i] = sched.level(name, t)
                        if parked[i] and level[i] > 0.0:  # engage: restart from the reading
                            self.channels[i].force_controller.reset()
                            parked[i] = False
                            # bumpless: the reference starts at the force there is
                            f_from[i] = min(f_meas[i], 0.0) if math.isfinite(f_meas[i]) else 0.0
                        elif level[i] == 1.0:
                            f_from[i] = 0.0
                    if switching is not None:
                        switching.support_set.set_levels(
                            {name: sched.level(name, t) for name in switched_sup}
                        )
                for i, ch in enumerate(self.channels):
                    f_des[i] = ch.reference.value(t)
                    if level[i] != 1.0:  # ramping from (to) the force at the switch
                        f_des[i] = level[i] * f_des[i] + (1.0 - level[i]) * f_from[i]
                    if parked[i]:  # released: the contact is only held still along the normal
                        f_star[i] = -PARK_DAMPING * vel[i]
                        f_used[i] = f_meas[i]
                        rejected[i] = False
                        continue
                    was_lost = statuses[i].contact_lost
                    f_star[i] = ch.force_controller.update(
                        meas[i],
                        f_des[i],
                        vel[i],
                        pos[i],
                        raw[i] if ch.fusion is not None else None,
                        self._variance[i],
                    )
                    statuses[i] = ch.force_controller.status
                    g = rel[i]
                    if was_lost and not statuses[i].contact_lost and g is not None:
                        # re-acquired: the surface is where the geometry is, less the deflection
                        # the reading gives with the stiffness known (fitted) for this contact
                        k_fit = ch.contact.stiffness
                        if ch.fusion is not None:
                            k_fit = ch.fusion.parameters["stiffness_N_per_m"]
                        depth = (
                            max(0.0, -raw[i]) / max(k_fit, 1.0) if math.isfinite(raw[i]) else 0.0
                        )
                        shift[i] += g + depth
                        restart = getattr(ch.fusion, "restart", None)
                        if callable(restart):
                            restart()
                    # a refused reading never goes further: the channel's own estimate stands in
                    refused = statuses[i].reading_rejected or bool(
                        getattr(ch.fusion, "rejected", False)  # a fusion refused the reading
                    )
                    rejected[i] = refused
                    f_used[i] = statuses[i].force_estimate if refused else f_meas[i]
                    if level[i] == 0.0 and meas[i] > release_at[i]:
                        parked[i] = True  # released and the force is gone: park the channel
                motion = stack_tasks(self.tasks, kin, t)
                if self.use_estimate:
                    for i, status in enumerate(statuses):
                        f_hat[i] = status.force_estimate
                else:
                    f_hat[:] = f_used
                problem = build_problem(kin, space, motion, f_star, f_hat, tau_known)
                out = ctrl.solve(problem)
                elapsed = time.perf_counter() - t0
                tau_out = out.tau
                tau = tau_out.clip(tau_min, tau_max)  # np.clip without its dispatch
                saturated = tau.tolist() != tau_out.tolist()
                for fc in force_controllers:
                    fc.set_saturated(saturated)
                record(k, t, q, v, tau, out, f_meas, f_used, f_des, f_star, rejected, points)
                record.statuses(k, statuses)
                record.motion(k, motion.error)
                self._events(events, t, statuses)
                log.saturated[k] = saturated
                log.controller_time_us[k] = elapsed * 1e6
                if self.supports:
                    self._record_supports(log, k, kin, out)
                done = k + 1
                if on_tick is not None:
                    on_tick(log, k)
                reading = plant.step(tau)
                if z_fall is not None and reading.q[2] < z_fall:
                    raise BaseFell(
                        f"the floating base fell: height {reading.q[2]:.3f} m, below "
                        f"{self.fall_fraction:g} × its start height ({z_fall:.3f} m)"
                    )
                if progress is not None and (k % step_every == 0 or k == n - 1):
                    progress(k + 1, n)
        except (_StopRequested, KeyboardInterrupt):
            log = log.truncated(done)
            log.meta["aborted"] = INTERRUPTED
            log.meta["interrupted_at_s"] = done * self.T
        except _ABORTS as exc:
            log = log.truncated(done)
            log.meta["aborted"] = f"{type(exc).__name__} at t = {done * self.T:.3f} s: {exc}"
            if isinstance(exc, BaseFell):
                log.meta["fell_at_s"] = done * self.T
        log.meta["ticks_done"] = done
        wall = time.perf_counter() - wall0
        log.meta["wall_time_s"] = wall
        fits = {}  # what the fusions learnt of the world: stiffness, damping, friction, offset
        for ch in self.channels:
            if ch.fusion is not None:
                fit = ch.fusion.parameters
                mates = [self.channels[j].contact.name for j in ch.mates]
                fit["friction"] = dict(zip(mates, fit["friction"], strict=True))
                fits[ch.contact.name] = fit
        if fits:
            log.meta["fusion_fit"] = fits
        for group in self.groups:
            members = [self.channels[i].contact.name for i in group.channels]
            fit = group.estimator.parameters
            log.meta.setdefault("wrench_fit", {}).update(
                {name: {key: fit[key][j] for key in fit} for j, name in enumerate(members)}
            )
        log.meta["contact_events"] = events
        log.meta["rejected_readings"] = {
            ch.contact.name: int(log.reading_rejected[:, i].sum())
            for i, ch in enumerate(self.channels)
        }
        log.meta["real_time_factor"] = (done * self.T) / wall if wall > 0 else float("inf")
        return log

    def ticks(self, duration: float | None = None) -> int:
        """Number of ticks of a run of ``duration`` [s] (default: the scenario's), checked.

        Raises:
            ConfigError: ``duration`` is not a finite number in (0, MAX_DURATION_S], or the log
                of the run (ticks × one tick's row) would not fit LOG_BUDGET_BYTES.

        """
        duration = self.scenario.spec.duration if duration is None else duration
        try:
            duration = float(duration)
        except (TypeError, ValueError):
            raise ConfigError(f"must be a number [s], got {duration!r}", field="duration") from None
        if not (np.isfinite(duration) and 0.0 < duration <= MAX_DURATION_S):
            raise ConfigError(
                f"must be a finite number in (0, {MAX_DURATION_S:g}] s, got {duration!r}",
                field="duration",
            )
        n = max(1, round(duration / self.T))
        row = self.log_row_bytes()
        if n * row > LOG_BUDGET_BYTES:
            raise ConfigError(
                f"{duration:g} s at {1 / self.T:g} Hz is {n} ticks × {row} bytes per tick = "
                f"{n * row / 2**20:.0f} MiB of log, over the budget of "
                f"{LOG_BUDGET_BYTES / 2**20:.0f} MiB: shorten the run or lower control_rate",
                field="duration",
            )
        return n

    def log_row_bytes(self) -> int:
        """Bytes of one tick of the run log (every array of :class:`RunLog` at one tick)."""
        probe = RunLog.allocate(
            1,
            nq=self.robot.nq,
            nv=self.robot.nv,
            nu=self.robot.nu,
            channels=tuple(ch.contact.name for ch in self.channels),
            motion_names=tuple(f"m{i}" for i in range(sum(t.dim for t in self.tasks))),
            level_names=("contact", "motion", "effort"),
            meta={},
            supports=tuple(s.name for s in self.supports),
        )
        return sum(v.nbytes for v in vars(probe).values() if isinstance(v, np.ndarray))

    def _resolve_contacts(
        self,
        kin: Kinematics,
        points: list[Array],
        meas: list[float],
        raw: list[float],
        vel: list[float],
        gaps: list[float | None],
    ) -> Array | None:
        """Each six-axis sensor's contacts' forces; returns Σ J_pᵀ f_t, or None without it.

        The channels of those contacts read their own estimated normal force (in ``meas`` and
        ``raw``, in place) instead of the projection of their sensor's force sum.
        """
        wrenches = self.plant.measured_wrenches().tolist()
        variances = self.plant.wrench_noise_variances().tolist()
        contacts = self.contacts
        tau = np.zeros(self.robot.nv) if self.compensate_friction else None
        # per group, the support masks of its contacts' bodies (fixed by their frames)
        masks = self.__dict__.get("_friction_masks")
        if masks is None and tau is not None:
            masks = [
                np.array([self.robot.support_mask(contacts[i].frame_id) for i in g.channels])
                for g in self.groups
            ]
            self.__dict__["_friction_masks"] = masks
        for g, group in enumerate(self.groups):
            if group.frame_id is None:  # fixed to the environment: world axes
                if group.origin is None:
                    raise ConfigError(f"six-axis sensor {group.sensor} has no frame and no origin")
                origin = group.origin.tolist()
                values = [*wrenches[group.sensor], *variances[group.sensor]]
                values += [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, *origin]
            else:
                R, o, _, _ = kin.frame_state(group.frame_id)  # lists (frame_pose's values)
                values = [*wrenches[group.sensor], *variances[group.sensor], *R[0], *R[1]]
                values += [*R[2], *o]
            members = group.channels
            normals, velocities = [], []
            for i in members:
                c = contacts[i]
                values += points[i].tolist()
                normals += c.normal.tolist()
                # the contact point's velocity from its frame's state (what point_velocity reads)
                velocities += point_state(kin.frame_state(c.frame_id), c.point.tolist())[1]
            values += normals
            values += [0.0 if gaps[i] is None else gaps[i] for i in members]
            values += [vel[i] for i in members]
            values += velocities
            values.append(1.0)
            normal, variance = group.estimator.update_packed(values)
            for j, i in enumerate(members):
                meas[i] = raw[i] = normal[j]
                self._variance[i] = variance[j]
            if tau is not None and masks is not None:  # Σ J_pᵀ f_t over the group's contacts
                group.estimator.friction_torque(kin.world_jacobians()[0], masks[g], tau)
        return tau

    def _fuse(
        self, kin: Kinematics, meas: list[float], vel: list[float], gaps: list[float | None]
    ) -> list[float]:
        """The fused readings (the channels with a fusion; the others as measured)."""
        channels = self.channels
        normal = {}  # N̂_j and slip direction ŝ_j of every contact a sensor mate needs
        for j, slip in self._slip.items():
            ch = channels[j]
            c = ch.contact
            ft = kin.frame_terms(c.frame_id)  # cached by the contact rows: plain floats
            v = ft.point_velocity(ft.rotate(c.point.tolist()))
            if ch.fusion is not None:
                n_j = ch.fusion.normal_force(gaps[j])
            else:  # a refused reading (NaN, a spike) must not reach the mates' regressors
                f_j = meas[j] if math.isfinite(meas[j]) and abs(meas[j]) <= 1e3 else 0.0
                n_j = -min(f_j, 0.0)
            depth = -gaps[j] if gaps[j] is not None and gaps[j] < 0.0 else 0.0
            normal[j] = (n_j, slip.update(v, c.normal.tolist(), depth, self.T))
        out = list(meas)
        for i in self.fused:
            ch = channels[i]
            n = ch.contact.normal.tolist()
            regressors = []  # N̂_j (n · ŝ_j): mate j's friction along this channel's normal
            for j in ch.mates:
                force, s = normal[j]
                regressors.append(force * (n[0] * s[0] + n[1] * s[1] + n[2] * s[2]))
            out[i] = ch.fusion.update(meas[i], gaps[i], vel[i], regressors, self._variance[i])
            # what the controller's reading carries (None: the fusion states no variance)
            self._variance[i] = getattr(ch.fusion, "output_variance", None)
        return out

    def _record_supports(self, log: RunLog, k: int, kin: Kinematics, out: ControlOutput) -> None:
        """Support wrenches and CoP of tick ``k``: the plant's truth and the controller's plan.

        The support frames are placed by the tick's kinematics (the encoders' configuration).
        """
        sums: dict[str, list] = {s.name: [] for s in self.supports}
        owner = {g: s.name for s in self.supports for g in s.geometries}
        for c in self.plant.true_contact_forces():
            name = owner.get(c.geometry)
            if name is not None:
                sums[name].append((c.point, c.force))
        origins = np.empty((len(self.supports), 3))
        normals = np.empty((len(self.supports), 3))
        wrench = np.zeros((len(self.supports), 6))
        for i, s in enumerate(self.supports):
            R, o = kin.frame_pose(s.frame_id)
            origins[i], normals[i] = o, R[:, 2]
            for p, f_on_env in sums[s.name]:
                F = -f_on_env  # the environment on the robot
                wrench[i, :3] += F
                wrench[i, 3:] += np.cross(p - o, F)
        log.support_wrench[k] = wrench
        log.support_cop[k] = center_of_pressure(wrench, origins, normals)
        planned = self._planned_wrenches(out)
        if planned is not None:
            log.support_wrench_cmd[k] = planned
            log.support_cop_cmd[k] = center_of_pressure(planned, origins, normals)

    def _planned_wrenches(self, out: ControlOutput) -> Array | None:
        """The controller's support wrenches in the log's support order, or None.

        ``out.support_wrenches`` may be a mapping keyed by support name or frame (the
        controller's own support names are matched through ``controller.supports`` frames), or
        a sequence in the order of ``controller.supports``; each wrench (6,) on the robot about
        the support frame origin, world axes. Supports it does not give are NaN.
        """
        given = getattr(out, "support_wrenches", None)
        if given is None:
            return None
        ctrl = self._planned_supports
        by_frame: dict[str, Array] = {}
        if isinstance(given, Mapping):
            frames = {getattr(c, "name", None): getattr(c, "frame", None) for c in ctrl}
            for key, w in given.items():
                by_frame[str(frames.get(key) or key)] = np.asarray(w, dtype=float)
        else:
            for c, w in zip(ctrl, given, strict=False):
                by_frame[str(c.frame)] = np.asarray(w, dtype=float)
        planned = np.full((len(self.supports), 6), np.nan)
        for i, s in enumerate(self.supports):
            w = by_frame.get(s.frame, by_frame.get(s.name))
            if w is not None and w.shape == (6,):
                planned[i] = w
        return planned

    def _events(self, events: list[dict], t: float, statuses: list[ForceControllerStatus]) -> None:
        """Append the contact losses and re-acquisitions of this tick to ``events``."""
        open_events = self._open_events  # the events of ``events`` not regained yet
        for ch, status in zip(self.channels, statuses, strict=True):
            name = ch.contact.name
            if status.contact_lost:
                if name not in open_events:
                    event = {
                        "channel": name,
                        "lost_s": t,
                        "cause": status.loss_cause,
                        "regained_s": None,
                    }
                    events.append(event)
                    open_events[name] = event
            elif name in open_events:
                open_events.pop(name)["regained_s"] = t

    def _controller_name(self) -> str:
        """The controller's ``name``, or its class name."""
        ctrl = self.controller
        return ctrl.name if isinstance(ctrl, Named) else type(ctrl).__name__

    def _meta(self, duration: float) -> dict:
        spec = self.scenario.spec
        return {
            "scenario": spec.name,
            "description": spec.description,
            "robot": spec.robot,
            "controller": self._controller_name(),
            "run_id": uuid.uuid4().hex,
            "dt": self.T,
            "duration_s": duration,
            "ticks_planned": max(1, round(duration / self.T)),
            "seed": spec.plant.seed,
            "physics_rate_hz": spec.plant.physics_rate,
            # each force channel's designed settling time t_s [s] (None: its design has none)
            "designed_settling_time_s": {
                ch.contact.name: getattr(getattr(ch.force_controller, "design", None), "t_s", None)
                for ch in self.channels
            },
            "surfaces": [s.model_dump() for s in spec.environment.surfaces],
            "faults": [f.model_dump() for f in spec.faults],
            "supports": [{"name": s.name, "frame": s.frame} for s in self.supports],
            "source": str(self.scenario.loaded.path) if self.scenario.loaded.path else None,
        }


def run_scenario(
    scenario: Scenario, duration: float | None = None, *, progress: ProgressFn | None = None
) -> RunLog:
    """Run ``scenario`` for ``duration`` [s] (default: its own) and return the log."""
    return Simulation(scenario).run(duration, progress=progress)
