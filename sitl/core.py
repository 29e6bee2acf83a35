"""The simulation core: parameters packed into the kernel's arrays, noise, and stepping.

:class:`SimCore` owns the plant and controller state and advances it through the compiled
kernel, many control periods per call when the inputs are known in advance (headless runs)
or one at a time (the SITL, whose inputs arrive over MAVLink). It knows nothing about
modes, arming or links; :mod:`sitl.vehicle` adds those.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from sitl import imu
from sitl.fast import kernel
from sitl.fast import layout as L
from sitl.flight import rate_gains
from sitl.flight.modes import rates_for
from sitl.model import airframe, thruster
from sitl.model.aero import steady_wind_ned
from sitl.model.plant import Plant, hover_trim
from sitl.sensors import lowpass_alpha

NOISE_CHUNK = 600  # control periods of noise drawn at a time


def pack_plant(
    plant: Plant,
    p: Mapping[str, float],
    dt: float,
    nsub: int,
    bias: np.ndarray,
    vib_phases: np.ndarray | None = None,
):
    """The plant parameter vector of :mod:`sitl.fast.layout`; ``vib_phases`` are the IMU
    vibration's start phases (:func:`sitl.imu.draw_phases`; default all 0)."""
    pp = np.zeros(L.PP_SIZE)
    pp[L.PP_MASS] = plant.mass
    pp[L.PP_IXX], pp[L.PP_IYY], pp[L.PP_IZZ] = np.diag(plant.inertia)
    pp[L.PP_G] = plant.gravity
    pp[L.PP_KT], pp[L.PP_KQ] = plant.k_t, plant.k_q
    pp[L.PP_KV], pp[L.PP_KTM], pp[L.PP_RES], pp[L.PP_IP] = plant.kv, plant.kt, plant.res, plant.ip
    pp[L.PP_ESC_SCALE] = thruster.esc_scale(plant.batt_v)
    pp[L.PP_ESC_ALPHA] = 1.0 if plant.esc_tau <= 0 else 1.0 - math.exp(-dt / plant.esc_tau)
    pp[L.PP_DRAG_T], pp[L.PP_DRAG_R] = plant.drag_t, plant.drag_r
    pp[L.PP_FLAP_K], pp[L.PP_FLAP_H] = plant.flap_k, plant.flap_h
    pp[L.PP_WIND_N : L.PP_WIND_D + 1] = steady_wind_ned(p["SIM_WIND_SPD"], p["SIM_WIND_DIR"])
    a = math.exp(-dt / p["SIM_WIND_TC"])
    pp[L.PP_TURB_A] = a
    pp[L.PP_TURB_B] = p["SIM_WIND_TURB"] * math.sqrt(1.0 - a * a)
    pp[L.PP_GYR_ALPHA] = lowpass_alpha(p["INS_GYRO_FILTER"], dt)
    pp[L.PP_ACC_ALPHA] = lowpass_alpha(p["INS_ACCEL_FILTER"], dt)
    pp[L.PP_DT] = dt
    pp[L.PP_NSUB] = nsub
    pp[L.PP_DELAY] = min(round(plant.esc_delay / dt), L.DELAY_RING - 1)
    pp[L.PP_GBX : L.PP_ABZ + 1] = bias
    if vib_phases is None:
        vib_phases = np.zeros((3, L.VIB_HARMONICS + 1))
    imu.pack(pp, p, 1.0 / dt, full_rotor_speed(plant), vib_phases)
    return pp


def full_rotor_speed(plant: Plant) -> float:
    """Steady rotor speed (rad/s) with the ESC at 2000 µs: the vibration's full speed."""
    volts = float(thruster.esc_curve(thruster.PWM_MAX)) * thruster.esc_scale(plant.batt_v)
    return imu.full_rotor_speed(plant.kv, plant.kt, plant.res, plant.k_q, volts)


def pack_controller(p: Mapping[str, float], control_hz: float) -> np.ndarray:
    """The controller parameter vector of :mod:`sitl.fast.layout` (degrees → radians here)."""
    cp = np.zeros(L.CP_SIZE)
    ts = 1.0 / control_hz
    cp[L.CP_TS] = ts
    cp[L.CP_ANG_P_R] = p["ATC_ANG_RLL_P"]
    cp[L.CP_ANG_P_P] = p["ATC_ANG_PIT_P"]
    cp[L.CP_ANGLE_MAX] = math.radians(p["ANGLE_MAX"])
    cp[L.CP_RATE_MAX] = math.radians(p["ATC_RATE_MAX"])
    cp[L.CP_YRATE_MAX] = math.radians(p["ATC_YRATE_MAX"])
    cp[L.CP_OUT_MAX] = p["ATC_OUT_MAX"]
    for a, axis in enumerate(rate_gains.AXES):
        block = L.CP_RAT0 + a * rate_gains.RG_SIZE
        cp[block : block + rate_gains.RG_SIZE] = [p[n] for n in rate_gains.param_names(axis)]
    cp[L.CP_THR_EXPO] = p["THR_EXPO"]
    cp[L.CP_THR_ULIM] = p["THR_ULIM"]
    cp[L.CP_THR_HOVER] = p["THR_HOVER"]
    cp[L.CP_THR_DZ] = p["THR_DZ"]
    cp[L.CP_SPEED_UP] = p["PILOT_SPEED_UP"]
    cp[L.CP_SPEED_DN] = p["PILOT_SPEED_DN"]
    cp[L.CP_POSZ_P] = p["PSC_POSZ_P"]
    cp[L.CP_VELZ_P] = p["PSC_VELZ_P"]
    cp[L.CP_VELZ_I] = p["PSC_VELZ_I"]
    cp[L.CP_ACCZ_K] = p["PSC_ACCZ_K"]
    cp[L.CP_ACCZ_MAX] = p["PSC_ACCZ_MAX"]
    cp[L.CP_LAND_SPEED] = p["LAND_SPEED"]
    cp[L.CP_AHRS_K] = min(ts / p["AHRS_TAU"], 1.0)
    cp[L.CP_MAG_K] = min(ts / p["AHRS_MAG_TAU"], 1.0)
    cp[L.CP_INAV_W] = p["INAV_Z_OMEGA"]
    cp[L.CP_POSXY_P] = p["PSC_POSXY_P"]
    cp[L.CP_VELXY_P] = p["PSC_VELXY_P"]
    cp[L.CP_LOIT_SPEED] = p["LOIT_SPEED"]
    cp[L.CP_LOIT_ANG_MAX] = math.radians(p["LOIT_ANG_MAX"])
    # The GPS acceleration is filtered like the accelerometer, so the two subtract cleanly.
    cp[L.CP_GPS_A_ALPHA] = 1.0 - math.exp(-2.0 * math.pi * p["INS_ACCEL_FILTER"] * ts)
    # The schedule reads the battery the vehicle has (its monitor reads SIM_BATT_V).
    cp[L.CP_GS_ON] = float(p["ATC_GS_ENABLE"])
    cp[L.CP_GS_THR_REF] = p["ATC_GS_THR_REF"]
    cp[L.CP_GS_V] = p["SIM_BATT_V"] / p["ATC_GS_V_REF"]
    cp[L.CP_GS_C1] = p["ATC_GS_C1"]
    cp[L.CP_GS_C2] = p["ATC_GS_C2"]
    cp[L.CP_GS_VEXP] = p["ATC_GS_VEXP"]
    cp[L.CP_GS_MAX] = p["ATC_GS_MAX"]
    return cp


class SimCore:
    """Plant, sensors and flight control state, advanced by the compiled kernel.

    Parameters
    ----------
    params : mapping
        Parameter values (a :class:`sitl.params.ParamStore` or a plain dict).
    seed : int
        Seed of every random number the simulation draws.
    """

    def __init__(self, params: Mapping[str, float], seed: int = 0) -> None:
        self.params = params
        self.seed = int(seed)
        root = np.random.default_rng(self.seed)
        self._rng_bias, self._rng_noise, self.rng_excitation = root.spawn(3)
        # a fourth stream of its own, so the vibration leaves the other three as they were
        self.vib_phases = imu.draw_phases(root.spawn(1)[0])
        self.plant = Plant.from_params(params)
        self.control_hz, self.nsub, self.dt = rates_for(params)
        self.n_rotors = self.plant.n_rotors
        g = self.plant.geometry
        self.geom = np.ascontiguousarray(np.stack([g.x, g.y, g.spin]))
        self.mixer = np.ascontiguousarray(airframe.mixer_matrix(g))
        self.trim = hover_trim(self.plant)
        self.bias = self._draw_bias()
        self.x = np.zeros(12 + self.n_rotors)
        self.aux = np.zeros(L.AX_SIZE)
        self.aux[L.AX_GROUND] = 1.0
        self.aux[L.AX_ACC + 2] = -self.plant.gravity
        imu.start_phases(self.aux, self.vib_phases)
        self.ring = np.zeros((L.DELAY_RING, self.n_rotors))
        self.cm = np.zeros(L.CM_SIZE)
        self.cm[L.CM_LAST_MODE] = -1
        self.tick = 0
        self.imu_samples = np.zeros((0, L.N_IMU))
        self._noise_fast = np.zeros((0, L.N_FAST))
        self._noise_tick = np.zeros((0, L.N_TICK))
        self._noise_pos = 0
        self.refresh()

    # -- parameters -------------------------------------------------------------------
    def _draw_bias(self) -> np.ndarray:
        p = self.params
        draw = self._rng_bias.normal(size=6)
        if not p["SIM_SENS_NOISE"]:
            return np.zeros(6)
        return np.concatenate([draw[:3] * p["SIM_GYR_BIAS"], draw[3:] * p["SIM_ACC_BIAS"]])

    @property
    def noise_on(self) -> bool:
        return bool(self.params["SIM_SENS_NOISE"])

    def refresh(self) -> None:
        """Re-read the parameters that can change in flight (gains, limits, realism)."""
        p = self.params
        plant = Plant.from_params(p)
        if plant.n_rotors != self.n_rotors:
            plant = self.plant  # a frame change takes effect on the next start
        self.plant = plant
        self.pp = pack_plant(
            plant,
            p,
            self.dt,
            self.nsub,
            self.bias if self.noise_on else 0 * self.bias,
            self.vib_phases,
        )
        self.cp = pack_controller(p, self.control_hz)

    # -- time ---------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.tick / self.control_hz

    @property
    def time_us(self) -> int:
        return round(self.tick * 1e6 / self.control_hz)

    # -- noise --------------------------------------------------------------------------
    @property
    def has_noise(self) -> bool:
        """Whether the flight draws random numbers at all (sensor noise or turbulence)."""
        return self.noise_on or self.params["SIM_WIND_TURB"] > 0.0

    def _noise(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Noise for the next ``n`` periods, drawn in fixed chunks so that the series
        does not depend on how the caller splits its steps."""
        if not self.has_noise:
            return np.zeros((0, L.N_FAST)), np.zeros((0, L.N_TICK))
        fast = np.empty((n * self.nsub, L.N_FAST))
        tick = np.empty((n, L.N_TICK))
        self.noise_into(fast, tick)
        return fast, tick

    def noise_into(self, fast: np.ndarray, tick: np.ndarray) -> None:
        """Write the noise of the next ``len(tick)`` periods into ``fast`` (``nsub`` rows
        per period) and ``tick``: the same series :meth:`run` would draw, without
        allocating (a batch of vehicles fills its own arrays)."""
        n = tick.shape[0]
        done = 0
        while done < n:
            avail = self._noise_tick.shape[0] - self._noise_pos
            if avail <= 0 and n - done >= NOISE_CHUNK and self._all_channels():
                # A whole chunk goes straight where it is wanted: the same numbers,
                # without a buffer to fill and copy.
                a, b = done, done + NOISE_CHUNK
                self._draw_noise_chunk(fast[a * self.nsub : b * self.nsub], tick[a:b])
                done = b
                continue
            if avail <= 0:
                self._draw_noise_chunk()
                continue
            take = min(avail, n - done)
            a = self._noise_pos
            fast[done * self.nsub : (done + take) * self.nsub] = self._noise_fast[
                a * self.nsub : (a + take) * self.nsub
            ]
            tick[done : done + take] = self._noise_tick[a : a + take]
            self._noise_pos += take
            done += take

    def _all_channels(self) -> bool:
        """Whether a chunk draws every fast channel (turbulence on)."""
        return self.params["SIM_WIND_TURB"] > 0.0

    def _draw_noise_chunk(self, fast=None, tick=None) -> None:
        """Draw the next chunk of noise into the buffer (``fast``, ``tick`` None) or into
        the given C-contiguous arrays (only when every channel is drawn)."""
        p = self.params
        rng = self._rng_noise
        n = NOISE_CHUNK * self.nsub
        own = fast is None
        # Drawing normals is most of the cost outside the kernel: turbulence channels are
        # drawn only when there is turbulence, straight into the chunk when all are.
        if self._all_channels():
            fast = np.empty((n, L.N_FAST)) if own else fast
            rng.standard_normal(out=fast)
        else:
            fast = np.zeros((n, L.N_FAST))
            fast[:, :6] = rng.standard_normal((n, 6))
        if own:
            tick = rng.standard_normal((NOISE_CHUNK, L.N_TICK))
        else:
            rng.standard_normal(out=tick)
        on = 1.0 if self.noise_on else 0.0
        gyr, acc = p["SIM_GYR_RND"] * on, p["SIM_ACC_RND"] * on
        fast *= np.array([gyr, gyr, gyr, acc, acc, acc, 1.0, 1.0, 1.0])
        tick *= np.array([p["SIM_BARO_RND"] * on, p["SIM_MAG_RND"] * on])
        if own:
            self._noise_fast, self._noise_tick, self._noise_pos = fast, tick, 0

    # -- stepping -----------------------------------------------------------------------
    def warm_up(self) -> None:
        """Compile the flight kernel now, without advancing the vehicle.

        numba compiles on the first call (about 10 s, then cached on disk): a vehicle that
        announced itself first would stay silent that long, longer than a ground station
        waits for a heartbeat. One disarmed period runs on copies of the state, with zero
        noise, so the vehicle's own series of states and noise is untouched.
        """
        inputs = np.zeros((1, L.IN_SIZE))
        kernel.run(
            self.x.copy(), self.aux.copy(), self.ring.copy(), self.cm.copy(), self.pp,
            self.cp, self.geom, self.mixer, inputs, np.zeros((self.nsub, L.N_FAST)),
            np.zeros((1, L.N_TICK)), np.zeros((1, L.R_SIZE)), np.zeros((self.nsub, L.N_IMU)),
        )  # fmt: skip

    @property
    def imu_rate_hz(self) -> float:
        """The IMU's sample rate: one sample per physics step."""
        return self.control_hz * self.nsub

    def run(self, inputs: np.ndarray) -> np.ndarray:
        """Advance ``len(inputs)`` control periods; returns their records (n, R_SIZE).

        With the IMU recorded (``INS_RAW_LOG_OPT``), :attr:`imu_samples` holds the run's
        IMU samples afterwards: ``nsub`` rows per period of pre- and post-filter gyro
        (:data:`~sitl.fast.layout.N_IMU`), the first taken one physics step after the
        period's start.
        """
        inputs = np.ascontiguousarray(inputs, dtype=np.float64)
        n = inputs.shape[0]
        rec = np.zeros((n, L.R_SIZE))
        rows = n * self.nsub if self.pp[L.PP_IMU_REC] > 0.5 else 0
        self.imu_samples = np.zeros((rows, L.N_IMU))
        fast, tick = self._noise(n)
        kernel.run(
            self.x,
            self.aux,
            self.ring,
            self.cm,
            self.pp,
            self.cp,
            self.geom,
            self.mixer,
            inputs,
            fast,
            tick,
            rec,
            self.imu_samples,
        )
        self.tick += n
        return rec
