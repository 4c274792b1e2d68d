"""What both plants report the same way: time, state, encoder and sensor readings.

:class:`SensorReadings` holds the reading side of the :class:`~wbc.plant.protocol.Plant`
protocol over a :class:`~wbc.plant.sensors.ForceSensorSuite`; a plant (the bundled pinocchio
simulator, the MuJoCo one) fills the attributes it reads while it steps its physics.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from wbc.plant.faults import FaultSchedule
from wbc.plant.protocol import JointReading
from wbc.plant.sensors import ForceSensorSuite, JointEncoders


class SensorReadings:
    """The plant's clock, state and sensor readings, from the attributes its physics updates.

    Attributes a subclass sets: ``sensors`` (the force-sensor suite), ``encoders``, ``faults``
    (None without faults), ``_T`` (control period [s]), ``_t`` [s], ``_q``, ``_v`` (true state),
    ``_buffer`` (the sensor delay line: channel columns, then the six-axis wrench columns),
    ``_faulted`` (the channel readings after faults), ``_variances`` and ``_wrench_variances``
    (the noise variances of the last sample).
    """

    sensors: ForceSensorSuite
    encoders: JointEncoders
    faults: FaultSchedule | None
    _T: float
    _t: float
    _q: NDArray[np.float64]
    _v: NDArray[np.float64]
    _buffer: NDArray[np.float64]
    _faulted: NDArray[np.float64]
    _variances: NDArray[np.float64]
    _wrench_variances: NDArray[np.float64]

    @property
    def control_period(self) -> float:
        """Control period T [s]."""
        return self._T

    @property
    def channel_names(self) -> tuple[str, ...]:
        """Force channel names, in the order of :meth:`measured_forces`."""
        return self.sensors.names

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t

    @property
    def q(self) -> NDArray[np.float64]:
        """True configuration (copy), shape (nq,)."""
        return self._q.copy()

    @property
    def v(self) -> NDArray[np.float64]:
        """True velocity (copy), shape (nv,)."""
        return self._v.copy()

    def joint_reading(self) -> JointReading:
        """Encoder readings at the current state."""
        q, v = self.encoders.read(self._q, self._v)
        return JointReading(self._t, q, v)

    def measured_forces(self) -> NDArray[np.float64]:
        """Per-channel sensor readings [N], shape (m,): bias, noise, delay and faults included.

        A channel in dropout reads NaN.
        """
        if self.faults is not None:
            return self._faulted.copy()
        return self.sensors.delayed(self._channel_buffer())

    def _channel_buffer(self) -> NDArray[np.float64]:
        """The channel columns of the sensor buffer (the whole buffer without six-axis sensors)."""
        m = len(self.sensors.channels)
        return self._buffer if self._buffer.shape[1] == m else self._buffer[:, :m]

    def measured_wrenches(self) -> NDArray[np.float64]:
        """Latest wrench of every six-axis sensor, in its axes, shape (S, 6): [F [N]; M [N·m]].

        Noise included, undelayed; the channel faults (dropout, stuck, spike) act on the channel
        readings of :meth:`measured_forces`, not here.
        """
        m = len(self.sensors.channels)
        return self._buffer[-1, m:].reshape(-1, 6).copy()

    def wrench_noise_variances(self) -> NDArray[np.float64]:
        """Per-axis noise variance of the latest wrenches [N², N²·m²], shape (S, 6)."""
        return self._wrench_variances.copy()

    @property
    def wrench_sensor_names(self) -> tuple[str, ...]:
        """Names of the six-axis sensors, in the order of :meth:`measured_wrenches`."""
        return self.sensors.wrench_names

    def noise_variances(self) -> NDArray[np.float64]:
        """Noise variance of the latest reading per channel [N²], shape (m,)."""
        return self._variances.copy()
