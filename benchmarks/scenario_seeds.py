"""Run a bundled scenario over several plant seeds: how its step metrics spread with the noise.

One seed is one draw of the sensor and actuation noise; stick-slip makes a contact run sensitive
to it, so a single run says little about a settling band. For each seed this prints, per force
channel, the slowest settling time of its steps, how many of them miss the target (not settled,
or settled later than ``--target`` s), the peak coupling into it [% of the step] and the largest
steady-state error [N]; then the totals over all seeds. ``--signal true`` (the default) judges
the plant's true normal force (the ``true_force`` metrics: 5 % band, 50-sample centred mean,
mean over the second half of each constant-force segment), ``--signal reading`` the noise-free
sensor reading (2 % band, 10 Hz low-pass).

``--sensing`` bounds what a better force estimate could give, on the same plant and controller:

- ``configured``: the scenario as written (its sensors, its fusion if any);
- ``noise-free``: the force controllers read the sensors without noise (no fusion): the
  controller's own limit;
- ``true-model``: each fused channel runs the fusion's complementary filter around the plant's own
  noise-free reading, i.e. a fusion whose contact model (stiffness, damping, the mates' friction)
  is exact. What is left is the sensor noise through the offset low-pass, which
  ``--offset-time-constant`` trades against how long a model error would persist.

    python benchmarks/scenario_seeds.py puma560_three_contacts_static --seeds 1 2 3 4 5 6
    python benchmarks/scenario_seeds.py puma560_three_contacts_moving --controller hqp
    python benchmarks/scenario_seeds.py puma560_three_contacts_moving --sensing true-model \
        --offset-time-constant 5
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

from wbc.config import NoiseSpec, load_scenario
from wbc.force_control import DeflectionFusion, FusionDesign
from wbc.force_control.fusion import RandomWalkGain
from wbc.force_control.noise import WindowedVariance
from wbc.report import compute_metrics
from wbc.scenario import Scenario, build_scenario
from wbc.simulation import Simulation

SENSING = ("configured", "noise-free", "true-model")


class TrueModelFusion:
    """The fusion's offset low-pass around an exact model: the plant's noise-free reading.

    fused = m + L[y − m], with m the true noise-free reading and L the offset low-pass of
    :class:`wbc.force_control.DeflectionFusion`: the Kalman filter of a random-walk offset whose
    steady time constant is ``offset_time_constant`` at ``reference_variance``, seen through R_k,
    the windowed variance of its residuals. Its error is the sensor noise through L alone.
    """

    def __init__(
        self, design: FusionDesign, T: float, n_mates: int, truth: Callable[[], float]
    ) -> None:
        self.design = design
        self.n_mates = n_mates
        self._truth = truth
        self._gain = RandomWalkGain.with_time_constant(
            T, design.offset_time_constant, design.reference_variance
        )
        self._noise = WindowedVariance(design.window, design.noise_floor, design.initial_variance)
        self.reset()

    def reset(self) -> None:
        """No offset yet: the first sample defines it."""
        self._noise.reset()
        self._offset = 0.0
        self._gain.reset()
        self.fused = 0.0

    @property
    def parameters(self) -> dict[str, Any]:
        """The exact model has no fitted parameters: the offset only."""
        return {"offset_N": self._offset, "friction": [None] * self.n_mates}

    @property
    def noise_variance(self) -> float:
        """On-line estimate of the reading's noise variance [N²]."""
        return self._noise.variance

    def normal_force(self, gap: float) -> float:
        """Unused: the exact model needs no mate's friction regressor."""
        del gap
        return 0.0

    def update(self, f_measured: float, *_: Any) -> float:
        """One tick: the fused reading [N]."""
        m = self._truth()
        residual = f_measured - m - self._offset
        self._offset += self._gain(self._noise.update(residual)) * residual
        self.fused = m + self._offset
        return self.fused


def build(
    name: str,
    controller: str,
    seed: int,
    sensing: str = "configured",
    offset_time_constant: float | None = None,
) -> Scenario:
    """The scenario with the chosen sensing (module docstring).

    ``offset_time_constant`` [s] replaces the fusions' own; a ``noise-free`` run has none.
    """
    if sensing not in SENSING:
        raise ValueError(f"sensing must be one of {SENSING}, got {sensing!r}")
    loaded = load_scenario(name)
    if sensing == "noise-free":
        spec = loaded.spec
        contacts = [c.model_copy(update={"fusion": None}) for c in spec.contacts]
        plant = spec.plant.model_copy(update={"noise": NoiseSpec()})
        spec = spec.model_copy(update={"contacts": contacts, "plant": plant})
        loaded = dataclasses.replace(loaded, spec=spec)
    sc = build_scenario(loaded, controller=controller, seed=seed)
    T = 1.0 / sc.spec.control_rate
    for i, ch in enumerate(sc.channels):
        if ch.fusion is None:
            continue
        design = ch.fusion.design
        if offset_time_constant is not None:
            design = dataclasses.replace(design, offset_time_constant=offset_time_constant)
        if sensing == "true-model":  # a six-axis channel reads its own contact's normal force
            own = sc.spec.plant.sensors.type == "six_axis"
            truth = lambda i=i, own=own: (  # noqa: E731
                sc.plant.true_channel_forces() if own else sc.plant.true_sensor_readings()
            )[i]
            ch.fusion = TrueModelFusion(design, T, ch.fusion.n_mates, truth)
        else:
            ch.fusion = DeflectionFusion(design, T, ch.fusion.k_s, ch.fusion.n_mates)
    return sc


def seed_row(
    name: str,
    controller: str,
    seed: int,
    target: float,
    duration: float | None = None,
    sensing: str = "configured",
    offset_time_constant: float | None = None,
    signal: str = "true",
) -> tuple[str, int, int, float, float]:
    """One run: (row, steps missing the target, steps, worst coupling [%], worst ss error [N])."""
    sc = build(name, controller, seed, sensing, offset_time_constant)
    log = Simulation(sc).run(duration)
    metrics = compute_metrics(log)
    cells, missed, steps, worst, error = [], 0, 0, 0.0, 0.0
    for channel, c in metrics["channels"].items():
        c = c["true_force"] if signal == "true" else c
        times = [r["settling_time_s"] for r in c["steps"]]
        late = sum(t is None or t > target for t in times)
        settled = [t for t in times if t is not None]
        slowest = f"{max(settled):.3f}" if settled else "—"
        coupling = c["peak_coupling_percent_of_step"]
        sse = c["steady_state_error_max_N"] or 0.0
        cells.append(
            f"{channel} {slowest} s ({late}/{len(times)} late) {coupling:4.1f} % {sse:.2f} N"
        )
        missed, steps, worst = missed + late, steps + len(times), max(worst, coupling)
        error = max(error, sse)
    if metrics.get("aborted"):
        cells.append(f"ABORTED: {metrics['aborted']}")
    return f"seed {seed}: " + " | ".join(cells), missed, steps, worst, error


def main(argv: Sequence[str] | None = None) -> int:
    """Print one row per seed and the totals."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="a bundled scenario name or a path")
    p.add_argument("--controller", default="analytic", choices=["analytic", "hqp"])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    p.add_argument("--target", type=float, default=0.35, help="settling target [s]")
    p.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    p.add_argument("--sensing", default="configured", choices=SENSING, help="see the docstring")
    p.add_argument(
        "--signal", default="true", choices=["true", "reading"], help="see the docstring"
    )
    p.add_argument(
        "--offset-time-constant",
        type=float,
        help="[s] the fusions' offset low-pass at R_ref (no effect with --sensing noise-free)",
    )
    args = p.parse_args(argv)
    tau = args.offset_time_constant
    if tau is not None and not (math.isfinite(tau) and tau > 0.0):
        p.error(f"--offset-time-constant must be > 0 [s], got {tau}")
    print(
        f"{args.scenario} [{args.controller}, sensing {args.sensing}, signal {args.signal}]: "
        f"slowest settling, steps later than {args.target} s, peak coupling, largest steady error"
    )
    missed = steps = 0
    worst = error = -math.inf
    for seed in args.seeds:
        row, m, n, w, e = seed_row(
            args.scenario,
            args.controller,
            seed,
            args.target,
            args.duration,
            args.sensing,
            tau,
            args.signal,
        )
        print(row, flush=True)
        missed, steps, worst, error = missed + m, steps + n, max(worst, w), max(error, e)
    print(
        f"all seeds: {steps - missed} of {steps} steps settle within {args.target} s; "
        f"worst coupling {worst:.1f} % of the step; largest steady-state error {error:.2f} N"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
