"""Streaming simulation engine: the 6-DOF model stepped by Newmark-beta, decimated to the output
rate, with measurement noise, and changes of crack, speed, torque and noise between calls.

Internal step and anti-aliasing: the model is integrated at ``D * sample_rate_hz`` with
``D = ceil(internal_rate_hz / sample_rate_hz)`` (200 kHz or more by default, which keeps the peak
error of delta below 0.5 %, see ``docs/dynamics.md``). The measured channels are low-pass
filtered by a linear-phase FIR designed like a measurement ADC's decimator (``anti_alias.py``),
flat to the usable band (``StreamingEngine.usable_band_hz``), and taken every D-th internal
sample (``output_stage.measure``; channels that are exact linear combinations of others, such as
delta, are combined after filtering, which is the same as filtering them).
The filter's delay is compensated by integrating ``(taps - 1) / 2`` internal steps ahead, so
sample ``k`` is the filtered response *at* ``k / sample_rate_hz``. ``mesh_stiffness_N_m``, time,
angle and index are exact point samples (they are model state, not measurements).

Noise: Gaussian, independent per channel and sample, with standard deviation ``noise_std`` times
the channel's RMS (about its mean) in healthy steady running at the engine's initial operating
point, measured once at construction (a sensor's noise floor does not follow the load). Seeded
(``numpy.random.default_rng(seed)``, whose deviates the compiled output stage draws in the order
of ``rng.standard_normal((n, channels))``), so runs are reproducible and the stream does not
depend on how it is cut into blocks.

Operating conditions: with an active ``OperatingProfile`` (``operating.py``: speed wander and
jitter, torque band) or during a speed ramp, speed and torque are updated on a fixed grid of
``UPDATE_INTERVAL_S`` (internal steps ``k * round(UPDATE_INTERVAL_S * internal rate)``): the
speed is constant over an interval, the torque follows a raised-cosine ramp across it to the next
update's value. The kernel integrates the pinion angle, so the mesh phase stays continuous
through every change. The grid counts from the start of the run, so this too is the same however
the run is cut into blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Collection, Sequence

import numpy as np

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.dynamics import DOF, GearDynamics
from gear_vibration_sim.model.params import GearPair
from gear_vibration_sim.model.stiffness import MeshStiffnessModel
from gear_vibration_sim.validation import require_int, require_range

from . import kernel, output_stage
from .anti_alias import anti_alias_taps
from .channels import CHANNEL_INDEX, CHANNEL_NAMES, MEASURED_CHANNELS, VELOCITY_NAMES
from .limits import (
    DEFAULT_INTERNAL_RATE_HZ,
    DEFAULT_NOISE_STD,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    DEFAULT_TORQUE_RAMP_S,
    PASS_FRACTION,
    check_noise_std,
    check_speed_rpm,
    check_torque_nm,
)
from .mesh_tables import MeshTables
from .operating import UPDATE_INTERVAL_S, OperatingProfile
from .operating_process import OperatingProcess

_NOISY = len(MEASURED_CHANNELS)
# Where output_stage.measure writes into the buffer behind a block (the channels, then the velocities):
# the measured channels, then the stiffness and the angle.
_RECORD_COLUMNS = np.array([CHANNEL_INDEX[name] if name in CHANNEL_INDEX
                            else len(CHANNEL_NAMES) + VELOCITY_NAMES.index(name)
                            for name in MEASURED_CHANNELS]
                           + [CHANNEL_INDEX["mesh_stiffness_N_m"], CHANNEL_INDEX["pinion_angle_rad"]])


def _selection(channels: Collection[str] | None) -> output_stage.Selection:
    """What the output stage computes for ``StreamingEngine.advance(channels=...)``."""
    if channels is None:
        return output_stage.selection()
    if isinstance(channels, str):
        raise ParameterError("channels", channels, "a collection of channel names, not one name")
    return output_stage.selection(frozenset(channels))


@dataclass(frozen=True, eq=False)
class SimulationBlock:
    """Samples ``start_index .. start_index + n - 1`` of a run.

    Attributes
    ----------
    start_index : int
        Index of the first sample since the start of the run.
    sample_rate : float
        Samples per second.
    columns : ndarray, shape (n, len(CHANNELS))
        The channels of ``channels.CHANNELS``, in that order.
    velocities : ndarray, shape (n, 6)
        Velocities in the order of ``VELOCITY_NAMES``.
    """

    start_index: int
    sample_rate: float
    columns: np.ndarray
    velocities: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return self.columns.shape[0]

    def column(self, name: str) -> np.ndarray:
        """One channel by name (``channels.CHANNEL_NAMES`` or ``VELOCITY_NAMES``)."""
        if name in CHANNEL_INDEX:
            return self.columns[:, CHANNEL_INDEX[name]]
        if name in VELOCITY_NAMES:
            return self.velocities[:, VELOCITY_NAMES.index(name)]
        raise KeyError(f"unknown channel {name!r}; known: {', '.join(CHANNEL_NAMES + VELOCITY_NAMES)}")

    @staticmethod
    def concatenate(parts: Sequence[SimulationBlock]) -> SimulationBlock:
        """One block of consecutive parts."""
        if len(parts) == 1:
            return parts[0]
        return SimulationBlock(parts[0].start_index, parts[0].sample_rate,
                               np.concatenate([p.columns for p in parts]),
                               np.concatenate([p.velocities for p in parts]))


class StreamingEngine:
    """The gear pair's vibration, produced block by block.

    Parameters
    ----------
    pair : GearPair
    speed_rpm : float
        Pinion speed, [``MIN_SPEED_RPM``, ``MAX_SPEED_RPM``] rpm (``limits``).
    torque_Nm : float
        Pinion (input) torque, [0, 1e4] N m; the gear carries ``T r_bg / r_bp``.
    crack : RootCrack or None
    sample_rate_hz : float
        Output rate; at most ``internal_rate_hz``.
    internal_rate_hz : float
        Lowest integration rate; the actual one is the next multiple of the output rate.
    noise_std : float
        Measurement noise, fraction of each channel's healthy RMS, [0, 1]; 0 turns it off.
    seed : int or None
        Seed of the noise generator.
    torque_ramp_s : float
        Duration of the raised-cosine ramp applied to every torque change (0 = step).
    newmark_beta : float
        Newmark beta in [1/12, 1/4]; 1/4 is average acceleration.
    noise_reference : ndarray or None
        Per-channel RMS the noise is relative to (``noise_reference`` of another engine, to share
        a noise floor); ``None`` measures healthy steady running at construction.
    profile : OperatingProfile or None
        Variation of speed and torque about their set points (``None``: none); seeded from
        ``seed`` by a generator of its own.
    """

    def __init__(self, pair: GearPair, *, speed_rpm: float = DEFAULT_SPEED_RPM,
                 torque_Nm: float = DEFAULT_TORQUE_NM, crack: RootCrack | None = None,
                 sample_rate_hz: float = DEFAULT_SAMPLE_RATE_HZ,
                 internal_rate_hz: float = DEFAULT_INTERNAL_RATE_HZ,
                 noise_std: float = DEFAULT_NOISE_STD, seed: int | None = None,
                 torque_ramp_s: float = DEFAULT_TORQUE_RAMP_S, newmark_beta: float = kernel.AVERAGE_ACCELERATION,
                 noise_reference: np.ndarray | None = None, profile: OperatingProfile | None = None):
        speed_rpm = check_speed_rpm(speed_rpm)
        omega = speed_rpm * math.pi / 30.0
        if profile is not None and not isinstance(profile, OperatingProfile):
            raise ParameterError("profile", profile, "an OperatingProfile or None")
        self.profile = profile if profile is not None else OperatingProfile()
        torque = check_torque_nm(torque_Nm)
        self._noise_std = check_noise_std(noise_std)
        internal_rate_hz = require_range("internal_rate_hz", internal_rate_hz, 1.0e3, 1.0e8, unit="Hz")
        self.sample_rate = require_range("sample_rate_hz", sample_rate_hz, 0.0, internal_rate_hz,
                                         low_open=True, unit="Hz (at most internal_rate_hz)")
        self.torque_ramp_s = require_range("torque_ramp_s", torque_ramp_s, 0.0, 10.0, unit="s")
        self.beta = require_range("newmark_beta", newmark_beta, kernel.FOX_GOODWIN, kernel.AVERAGE_ACCELERATION)
        if seed is not None:
            require_int("seed", seed, 0)
        self.seed = seed
        self.decimation = math.ceil(internal_rate_hz / self.sample_rate - 1e-9)
        self.internal_rate = self.decimation * self.sample_rate
        self._h = 1.0 / self.internal_rate
        self._update_steps = max(1, round(UPDATE_INTERVAL_S * self.internal_rate))
        # Speed: set point ramping linearly from _omega_from to _omega_to; _omega is the speed
        # the kernel integrates with (set point times the profile's factor).
        self._omega = self._omega_from = self._omega_to = omega
        self._speed_ramp_start = 0.0
        self._speed_ramp_s = 0.0
        self._speed_factor = 1.0

        self._healthy_model = MeshStiffnessModel(pair)
        self.dynamics = GearDynamics(self._healthy_model)
        self._check_stability()
        self._geometry = kernel.pack_geometry(self.dynamics)
        self._model = kernel.pack_model(self.dynamics)
        self._events = self.dynamics.event_phases()
        self._taps = anti_alias_taps(self.internal_rate, self.sample_rate)
        self._lead = (len(self._taps) - 1) // 2

        # The run starts at the static equilibrium of the initial crack: no start-up transient from it.
        initial = self._healthy_model.with_crack(crack)
        self._crack: RootCrack | None = initial.crack
        self._set_tables(MeshTables.from_model(initial))
        # Torque: set point ramp (_torque_*), and the ramp the kernel follows (_drive_*), which is
        # the set point's unless the profile varies the torque.
        self._torque_from = self._torque_to = torque
        self._ramp_start = 0.0
        self._drive = (torque, torque, 0.0, self.torque_ramp_s)
        self._process = OperatingProcess(self.profile, seed) if self.profile.active else None
        self._last_update = -1               # internal step of the last update applied
        self._rng = np.random.default_rng(seed)
        self._reset_state()
        if noise_reference is None:
            # The speed as given: converted back from rad/s, 10 rpm is 9.999999999999998.
            quiet = StreamingEngine(pair, speed_rpm=speed_rpm, torque_Nm=torque,
                                    sample_rate_hz=self.sample_rate, internal_rate_hz=internal_rate_hz,
                                    noise_std=0.0, newmark_beta=self.beta, noise_reference=np.zeros(_NOISY))
            revolution = max(1, round(self.sample_rate * 2.0 * math.pi / self._omega))
            measured = np.empty((2 * revolution, _NOISY + 2))
            quiet._advance_reference(revolution, measured)    # settle the start-up transient
            quiet._advance_reference(2 * revolution, measured)
            noise_reference = measured[:, :_NOISY].std(axis=0)
        self.noise_reference = np.array(noise_reference, dtype=float)
        if self.noise_reference.shape != (_NOISY,) or not np.all(np.isfinite(self.noise_reference)):
            raise ParameterError("noise_reference", noise_reference, f"{_NOISY} finite RMS values")

    # -- state ------------------------------------------------------------------------------
    def _reset_state(self) -> None:
        """Static equilibrium at angle 0, time 0, and the filter history of that state."""
        d = self.dynamics
        self._d = d.static_deflection(*self._tables.state(d, 0.0), self._torque_to)
        self._v = np.zeros(DOF)
        self._a = np.zeros(DOF)
        self._clock = kernel.new_clock(0.0, self._geometry, self._events)
        self._steps = 0                      # internal steps integrated
        self._emitted = 0                    # output samples returned
        k, _ = self._tables.state(d, 0.0)
        initial = dict(zip(("x_p", "y_p", "theta_p", "x_g", "y_g"), self._d),
                       force=k * (d.mesh_vector @ self._d), stiffness=k)
        record = np.array([initial.get(name, 0.0) for name in kernel.OUTPUT_ROWS])
        self._refresh_acceleration()         # the rigid-free remainder of the static state: ~0
        # Internal samples -lead .. 0 at the initial state: the run starts from rest at equilibrium.
        self._history = np.repeat(record[:, None], self._lead + 1, axis=1)
        self._history_start = -self._lead    # internal index of history[:, 0]
        self._history_fill = self._lead + 1  # columns of history in use

    def _check_stability(self) -> None:
        if self.beta >= kernel.AVERAGE_ACCELERATION:
            return
        # Conditionally stable for omega_max h < 1 / sqrt(gamma/2 - beta); keep a 20 % margin.
        d = self.dynamics
        k = np.diag(d.support_stiffness) + 2.0 * d.mean_stiffness * np.outer(d.mesh_vector, d.mesh_vector)
        omega_max = math.sqrt(max(np.linalg.eigvals(k / d.mass[:, None]).real))
        limit = 1.0 / math.sqrt(kernel.GAMMA / 2 - self.beta)
        if omega_max * self._h > 0.8 * limit:
            raise ParameterError("internal_rate_hz", self.internal_rate,
                                 f">= {omega_max / (0.8 * limit):.0f} Hz for newmark_beta = {self.beta:g}")

    @property
    def time(self) -> float:
        """Time of the next output sample, s."""
        return self._emitted / self.sample_rate

    @property
    def usable_band_hz(self) -> float:
        """Upper edge of the alias-free band, Hz: the anti-aliasing filter's pass-band edge
        (``PASS_FRACTION`` x the output rate). Content above it, up to half the output rate, may
        hold folded transition-band content; analyse only [0, usable_band_hz]."""
        return PASS_FRACTION * self.sample_rate

    @property
    def internal_steps(self) -> int:
        """Internal integration steps taken so far (including the filter's look-ahead)."""
        return self._steps

    @property
    def samples_emitted(self) -> int:
        """Output samples returned so far."""
        return self._emitted

    @property
    def speed_rpm(self) -> float:
        """Speed set point the engine is heading to (the end of a ramp in progress), rpm."""
        return self._omega_to * 30.0 / math.pi

    @property
    def speed_now_rpm(self) -> float:
        """Speed of the integration at its current step (ramp and profile included), rpm; the
        integration runs the anti-aliasing filter's half length ahead of the output."""
        return self._omega * 30.0 / math.pi

    @property
    def torque_now_Nm(self) -> float:
        """Torque of the integration at its current step (ramp and profile included), N m."""
        return self._torque_at(self._steps * self._h)

    @property
    def torque_Nm(self) -> float:
        """Torque the engine is heading to (the end of a ramp in progress)."""
        return self._torque_to

    @property
    def noise_std(self) -> float:
        return self._noise_std

    @property
    def crack(self) -> RootCrack | None:
        return self._crack

    @property
    def mesh_stiffness_model(self) -> MeshStiffnessModel:
        """Healthy model of the pair."""
        return self._healthy_model

    # -- changes between calls ----------------------------------------------------------------
    def set_crack(self, crack: RootCrack | None) -> None:
        """Replace the crack (``None`` or zero depth heals it). Validated before anything changes."""
        model = self._healthy_model.with_crack(crack)
        self._set_tables(MeshTables.from_model(model))
        self._crack = model.crack
        self._refresh_acceleration()

    def set_speed(self, speed_rpm: float, ramp_s: float = 0.0) -> None:
        """New pinion speed from the current instant, at once or by a linear ramp over
        ``ramp_s`` seconds ([0, 1000]; held constant over each update interval); the angle
        stays continuous."""
        target = check_speed_rpm(speed_rpm) * math.pi / 30.0
        ramp_s = require_range("ramp_s", ramp_s, 0.0, 1000.0, unit="s")
        now = self._steps * self._h
        self._omega_from = self._nominal_omega(now)
        self._omega_to = target
        self._speed_ramp_start = now
        self._speed_ramp_s = ramp_s
        self._omega = self._nominal_omega(now) * self._speed_factor

    def set_torque(self, torque_Nm: float) -> None:
        """Ramp the torque to a new value over ``torque_ramp_s`` from the current instant."""
        target = check_torque_nm(torque_Nm)
        now = self._steps * self._h
        self._torque_from = self._torque_at(now)
        self._torque_to = target
        self._ramp_start = now
        if self._process is None or self.profile.torque_band_fraction == 0.0:
            self._drive = (self._torque_from, target, now, self.torque_ramp_s)

    def set_noise(self, noise_std: float) -> None:
        """New relative noise level."""
        self._noise_std = check_noise_std(noise_std)

    def _torque_at(self, t: float) -> float:
        """Torque the kernel applies at time ``t``."""
        return kernel.torque_at(t, *self._drive)

    def _nominal_omega(self, t: float) -> float:
        """Speed set point at time ``t`` (linear ramp), rad/s."""
        if self._speed_ramp_s <= 0.0 or t >= self._speed_ramp_start + self._speed_ramp_s:
            return self._omega_to
        x = max(t - self._speed_ramp_start, 0.0) / self._speed_ramp_s
        return self._omega_from + (self._omega_to - self._omega_from) * x

    def _updating(self) -> bool:
        """Whether the update grid is in use: a profile, or a speed ramp not yet at its end."""
        return self._process is not None or self._omega != self._omega_to

    def _update(self) -> None:
        """Speed and torque for the update interval that starts at the current step."""
        t = self._steps * self._h
        if self._process is not None:
            self._speed_factor, _ = self._process.factors()
            self._process.step()
            if self.profile.torque_band_fraction > 0.0:
                _, torque_factor = self._process.factors()
                end = t + self._update_steps * self._h
                nominal = kernel.torque_at(end, self._torque_from, self._torque_to, self._ramp_start,
                                           self.torque_ramp_s)
                self._drive = (self._torque_at(t), nominal * torque_factor, t, self._update_steps * self._h)
        self._omega = self._nominal_omega(t) * self._speed_factor
        self._last_update = self._steps

    def _set_tables(self, tables: MeshTables) -> None:
        self._tables = tables
        self._phase_table, self._variant_of = tables.phase_table(self.dynamics)
        self._step_table = kernel.step_table(self._phase_table, self._h, self.beta, self._model, self._geometry)

    def _refresh_acceleration(self) -> None:
        kernel.initial_acceleration(self._d, self._v, self._a, self._clock, self._torque_at(self._steps * self._h),
                                    self._model, self._geometry, self._events, self._phase_table, self._variant_of)

    # -- stepping -------------------------------------------------------------------------------
    def _integrate(self, n_steps: int) -> None:
        """Integrate at least ``n_steps`` internal steps, appending them to the filter history.

        While the update grid is in use, whole update intervals are integrated, each in one
        kernel call (the kernel's times count from the first step of a call, so the same calls
        give the same bits however the output is cut into blocks)."""
        end = self._steps + n_steps
        while self._steps < end:
            chunk = end - self._steps
            if self._updating():
                if self._steps % self._update_steps == 0 and self._last_update != self._steps:
                    self._update()
                chunk = self._update_steps - self._steps % self._update_steps
            need = self._history_fill + chunk
            if need > self._history.shape[1]:
                grown = np.empty((self._history.shape[0], max(need, 2 * self._history.shape[1])))
                grown[:, :self._history_fill] = self._history[:, :self._history_fill]
                self._history = grown
            kernel.integrate(self._d, self._v, self._a, self._clock, self._steps, chunk, self._h, self.beta,
                             self._omega, *self._drive, self._model, self._geometry, self._events,
                             self._phase_table, self._step_table, self._variant_of,
                             self._history[:, self._history_fill - 1:need])
            self._steps += chunk
            self._history_fill = need

    def _advance_raw(self, n: int, out: np.ndarray, columns: np.ndarray,
                     measured: output_stage.Selection) -> None:
        """The next ``n`` output samples (see ``output_stage.measure``): the measured channels
        (``channels.MEASURED_CHANNELS``, noise added; those not ``measured`` NaN), the stiffness
        and the angle into ``out[:, columns]``."""
        first = self._emitted * self.decimation                 # internal index of the first sample
        last_needed = (self._emitted + n - 1) * self.decimation + self._lead
        # One step more than the filter needs: a jump in the next step corrects the last sample.
        new = last_needed + 1 - self._steps if n > 0 else 0
        if new > 0:
            self._integrate(new)
        offset = first - self._lead - self._history_start      # history column of the first tap
        output_stage.measure(self._history, self._taps, offset, self.decimation, n, self._model, self._geometry,
                       self._noise_std * self.noise_reference, self._rng, out, columns,
                       measured.wanted, measured.filtered_rows)
        self._emitted += n
        # Keep the columns the next output sample's filter still needs, moved to the front.
        keep_from = min(self._emitted * self.decimation - self._lead - self._history_start,
                        self._history_fill - 1)
        kept = self._history_fill - keep_from
        self._history[:, :kept] = self._history[:, keep_from:self._history_fill]
        self._history_fill = kept
        self._history_start += keep_from

    def _advance_reference(self, n: int, out: np.ndarray) -> None:
        """The next ``n`` samples of every measured column into ``out[:n]``, in calls of at most
        a second of samples: the internal history a call holds stays bounded at slow speeds."""
        step = max(1, round(self.sample_rate))
        for first in range(0, n, step):
            count = min(step, n - first)
            self._advance_raw(count, out[first:first + count], np.arange(_NOISY + 2),
                              output_stage.selection())

    def advance(self, n_samples: int, *, channels: Collection[str] | None = None) -> SimulationBlock:
        """Produce the next ``n_samples`` output samples (any number, 0 included).

        Parameters
        ----------
        n_samples : int
            Samples to produce.
        channels : collection of str or None
            The channels to give, of ``CHANNEL_NAMES`` and ``VELOCITY_NAMES``; the others are
            NaN, but for the index, the time, the angle and the stiffness (model state, always
            given). ``None``: all. Measuring fewer channels costs less (the anti-aliasing
            filter is most of the output stage). A channel's samples are the same whatever else
            is asked for, and so is the rest of the run: the noise of every channel is drawn.

        Raises
        ------
        ParameterError
            If ``n_samples`` is negative or a channel is not one of the names above.
        """
        n = require_int("n_samples", n_samples, 0)
        measured = _selection(channels)
        start = self._emitted
        # One buffer: the block's channels, then the velocities (both returned as views).
        record = np.empty((n, len(CHANNEL_NAMES) + len(VELOCITY_NAMES)))
        self._advance_raw(n, record, _RECORD_COLUMNS, measured)
        columns = record[:, :len(CHANNEL_NAMES)]
        columns[:, CHANNEL_INDEX["sample_index"]] = np.arange(start, start + n)
        columns[:, CHANNEL_INDEX["time_s"]] = columns[:, CHANNEL_INDEX["sample_index"]] / self.sample_rate
        return SimulationBlock(start, self.sample_rate, columns, record[:, len(CHANNEL_NAMES):])
