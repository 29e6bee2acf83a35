"""The compiled inner loop: sensors, estimation, flight control, mixer and physics.

One call advances any number of control periods. Each period: the flight software reads
the filtered sensors, estimates attitude and altitude, runs the mode's set-points, the
cascade controller and the mixer (4.16), records what it did, then the physics takes
``nsub`` Runge-Kutta steps with the PWM held (zero-order hold) through the propulsion
delay, the ESC (3.37) and the motors (3.33).

The physics here is the component form (3.36a–l); :mod:`sitl.model.rigid_body` is the
readable vector form (3.34) that tests hold this one to.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sitl.fast.imu import imu_sample, mean_rotor_speed, notch_fundamental, notch_update
from sitl.fast.layout import (
    AX_ACC,
    AX_ESC_V,
    AX_GROUND,
    AX_GYR,
    AX_RING_IX,
    AX_TURB,
    CM_ALT,
    CM_ALT_I,
    CM_ALT_TGT,
    CM_CLIMB,
    CM_GPS_A,
    CM_GPS_OK,
    CM_GPS_V,
    CM_LAST_ARMED,
    CM_LAST_MODE,
    CM_LAST_UW,
    CM_PID0,
    CM_PITCH,
    CM_POS_ON,
    CM_ROLL,
    CM_YAW,
    CP_ACCZ_K,
    CP_ACCZ_MAX,
    CP_AHRS_K,
    CP_ANG_P_P,
    CP_ANG_P_R,
    CP_ANGLE_MAX,
    CP_GPS_A_ALPHA,
    CP_GS_C1,
    CP_GS_C2,
    CP_GS_MAX,
    CP_GS_ON,
    CP_GS_THR_REF,
    CP_GS_V,
    CP_GS_VEXP,
    CP_INAV_W,
    CP_LAND_SPEED,
    CP_LOIT_ANG_MAX,
    CP_LOIT_SPEED,
    CP_MAG_K,
    CP_OUT_MAX,
    CP_POSXY_P,
    CP_POSZ_P,
    CP_RAT_END,
    CP_RAT_PIT,
    CP_RAT_RLL,
    CP_RAT_YAW,
    CP_RATE_MAX,
    CP_SPEED_DN,
    CP_SPEED_UP,
    CP_THR_DZ,
    CP_THR_EXPO,
    CP_THR_HOVER,
    CP_THR_ULIM,
    CP_TS,
    CP_VELXY_P,
    CP_VELZ_I,
    CP_VELZ_P,
    CP_YRATE_MAX,
    DELAY_RING,
    IN_ARMED,
    IN_EXC,
    IN_EXC_AXIS,
    IN_MODE,
    IN_PITCH,
    IN_POSHOLD,
    IN_RATE_ONLY,
    IN_ROLL,
    IN_THR,
    IN_YAW,
    PP_ABX,
    PP_ACC_ALPHA,
    PP_DELAY,
    PP_DRAG_R,
    PP_DRAG_T,
    PP_DT,
    PP_ESC_ALPHA,
    PP_ESC_SCALE,
    PP_FLAP_H,
    PP_FLAP_K,
    PP_G,
    PP_GBX,
    PP_GYR_ALPHA,
    PP_HN_ON,
    PP_IMU_EXT,
    PP_IP,
    PP_IXX,
    PP_IYY,
    PP_IZZ,
    PP_KQ,
    PP_KT,
    PP_KTM,
    PP_KV,
    PP_MASS,
    PP_NSUB,
    PP_RES,
    PP_TURB_A,
    PP_TURB_B,
    PP_WIND_D,
    PP_WIND_E,
    PP_WIND_N,
    R_ALT,
    R_ALT_TGT,
    R_AX,
    R_CLIMB,
    R_EXC,
    R_GROUND,
    R_OMEGA,
    R_P,
    R_PDES,
    R_PITCH,
    R_PITCH_CMD,
    R_PWM,
    R_ROLL,
    R_ROLL_CMD,
    R_THRUST,
    R_TRUTH,
    R_UP,
    R_UQ,
    R_UR,
    R_UW,
    R_YAW,
    R_YAWRATE_CMD,
)
from sitl.flight.altitude import altitude_step, climb_from_stick, position_step
from sitl.flight.attitude import angle_to_rate, rate_loop
from sitl.flight.mixer import mix
from sitl.flight.pid import PID_SIZE, pid_reset
from sitl.flight.rate_gains import RG_SPW
from sitl.flight.schedule import schedule_factor
from sitl.flight.throttle import throttle_map
from sitl.model.thruster import ESC_POLY, PWM_MAX, PWM_MIN
from sitl.sensors import accel_tilt, wrap_pi

STABILIZE, ALT_HOLD, LOITER, LAND, SYSTEMID = 0, 2, 5, 9, 25
# Floating-point licence for the physics: reassociation and contraction (FMA) but not
# "no NaN/Inf" assumptions, so a diverging state still shows as NaN. Results stay
# deterministic on one machine and within 1e-12 of the reference (tests).
PHYSICS_MATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
A3, A2, A1, A0 = ESC_POLY
N_STATE_BODY = 12


@njit(cache=True)
def esc_volts(pwm: float, scale: float) -> float:
    """(3.37) scaled to the battery; at or below 1000 µs the ESC stops the motor."""
    if pwm <= PWM_MIN:
        return 0.0
    d = min(pwm, PWM_MAX)
    return max((((A3 * d + A2) * d + A1) * d + A0) * scale, 0.0)


@njit(cache=True, fastmath=PHYSICS_MATH, _nrt=False)
def derivative(x, volts, wind_n, wind_e, wind_d, pp, geom, out, f):
    """Component form (3.36a–l) plus the motors (3.33); writes dx/dt into ``out``.

    The specific force (what an ideal accelerometer reads) falls out of the same terms
    and is written into ``f``, saving the IMU a second evaluation.
    """
    u, v, w = x[3], x[4], x[5]
    phi, theta, psi = x[6], x[7], x[8]
    p, q, r = x[9], x[10], x[11]
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    tt = st / ct

    # Rows of R_L (3.4).
    r11, r12, r13 = ct * cp, ct * sp, -st
    r21, r22, r23 = sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct
    r31, r32, r33 = cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct

    # Rotors: (3.22)–(3.25), (3.28), (3.35).
    kt, kq = pp[PP_KT], pp[PP_KQ]
    fw = 0.0
    mp = 0.0
    mq = 0.0
    mr = 0.0
    wg = 0.0
    n = geom.shape[1]
    for i in range(n):
        om = x[12 + i]
        t_i = kt * om * om
        fw += t_i
        mp -= geom[1, i] * t_i
        mq += geom[0, i] * t_i
        mr -= geom[2, i] * kq * om * om
        wg -= geom[2, i] * om

    # Velocity relative to the air, in the body frame.
    ua = u - (r11 * wind_n + r12 * wind_e + r13 * wind_d)
    va = v - (r21 * wind_n + r22 * wind_e + r23 * wind_d)
    wa = w - (r31 * wind_n + r32 * wind_e + r33 * wind_d)

    m = pp[PP_MASS]
    g = pp[PP_G]
    a_t = pp[PP_DRAG_T]
    kf = pp[PP_FLAP_K] * fw
    fx_flap = -kf * ua
    fy_flap = -kf * va
    h = pp[PP_FLAP_H]

    f[0] = (fx_flap - a_t * ua) / m
    f[1] = (fy_flap - a_t * va) / m
    f[2] = -(fw + a_t * wa) / m
    out[0] = r11 * u + r21 * v + r31 * w  # (3.36a)
    out[1] = r12 * u + r22 * v + r32 * w  # (3.36b)
    out[2] = r13 * u + r23 * v + r33 * w  # (3.36c)
    out[3] = r * v - q * w - st * g - (a_t * ua - fx_flap) / m  # (3.36d)
    out[4] = p * w - r * u + sf * ct * g - (a_t * va - fy_flap) / m  # (3.36e)
    out[5] = q * u - p * v + cf * ct * g - fw / m - a_t * wa / m  # (3.36f)
    out[6] = p + sf * tt * q + cf * tt * r  # (3.36g)
    out[7] = cf * q - sf * r  # (3.36h)
    out[8] = (sf * q + cf * r) / ct  # (3.36i)
    ixx, iyy, izz = pp[PP_IXX], pp[PP_IYY], pp[PP_IZZ]
    jp = pp[PP_IP]
    a_r = pp[PP_DRAG_R]
    out[9] = ((iyy - izz) * q * r + mp + jp * q * wg - a_r * p + h * fy_flap) / ixx  # (3.36j)
    out[10] = ((izz - ixx) * r * p + mq - jp * p * wg - a_r * q - h * fx_flap) / iyy  # (3.36k)
    out[11] = ((ixx - iyy) * p * q + mr - a_r * r) / izz  # (3.36l)

    kv, ktm, res = pp[PP_KV], pp[PP_KTM], pp[PP_RES]
    for i in range(n):
        om = x[12 + i]
        acc = (ktm * (volts[i] - kv * om) / res - kq * om * om) / jp  # (3.33)
        if om <= 0.0 and acc < 0.0:
            acc = 0.0
        out[12 + i] = acc


@njit(cache=True, fastmath=PHYSICS_MATH, _nrt=False)
def rk4(x, volts, wn, we, wd, pp, geom, dt, k1, k2, k3, k4, tmp, f0, fs):
    """Classical Runge-Kutta step, inputs held over the step.

    ``f0`` receives the specific force at the start of the step, ``fs`` is scratch.
    """
    n = x.shape[0]
    derivative(x, volts, wn, we, wd, pp, geom, k1, f0)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * dt * k1[i]
    derivative(tmp, volts, wn, we, wd, pp, geom, k2, fs)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * dt * k2[i]
    derivative(tmp, volts, wn, we, wd, pp, geom, k3, fs)
    for i in range(n):
        tmp[i] = x[i] + dt * k3[i]
    derivative(tmp, volts, wn, we, wd, pp, geom, k4, fs)
    for i in range(n):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for i in range(N_STATE_BODY, n):
        if x[i] < 0.0:
            x[i] = 0.0


@njit(cache=True, _nrt=False)
def ground_contact(x, pp, geom) -> float:
    """Rest on the ground (z = 0 in NED) without tunnelling or bouncing.

    Below or at the ground with less thrust than weight, the vehicle stops dead, level,
    keeping its heading; with more thrust it is free to climb. Returns 1.0 when resting.
    """
    if x[2] < 0.0:
        return 0.0
    kt = pp[PP_KT]
    fw = 0.0
    for i in range(geom.shape[1]):
        fw += kt * x[12 + i] * x[12 + i]
    if fw < pp[PP_MASS] * pp[PP_G]:
        x[2] = 0.0
        for i in range(3, 8):
            x[i] = 0.0
        for i in range(9, 12):
            x[i] = 0.0
        return 1.0
    x[2] = 0.0
    # Lifting off: only upward earth-frame velocity survives the contact.
    st, ct = math.sin(x[7]), math.cos(x[7])
    sf, cf = math.sin(x[6]), math.cos(x[6])
    vd = -st * x[3] + sf * ct * x[4] + cf * ct * x[5]
    if vd > 0.0:
        x[3] += st * vd
        x[4] -= sf * ct * vd
        x[5] -= cf * ct * vd
    return 0.0


@njit(cache=True, fastmath=PHYSICS_MATH, _nrt=False)
def physics_step(x, aux, ring, pwm, pp, geom, noise_row, has_noise, work, f, imu, imu_ix):
    """One physics step: delay line, ESC, wind, RK4, ground, IMU sampling and filtering.

    With vibration, the notch, the second-order low-pass or the IMU record on
    (``PP_IMU_EXT``) the IMU is :func:`sitl.fast.imu.imu_sample`'s, which writes the pre-
    and post-filter gyro into row ``imu_ix`` of ``imu`` when recorded; else the plain
    first-order filters.
    """
    n = geom.shape[1]
    dt = pp[PP_DT]
    ix = int(aux[AX_RING_IX])
    for i in range(n):
        ring[ix, i] = pwm[i]
    rd = (ix - int(pp[PP_DELAY])) % DELAY_RING
    aux[AX_RING_IX] = (ix + 1) % DELAY_RING
    volts = work[4]
    a_esc = pp[PP_ESC_ALPHA]
    for i in range(n):
        v_cmd = esc_volts(ring[rd, i], pp[PP_ESC_SCALE])
        aux[AX_ESC_V + i] += a_esc * (v_cmd - aux[AX_ESC_V + i])
        volts[i] = aux[AX_ESC_V + i]

    if has_noise:
        for j in range(3):
            aux[AX_TURB + j] = pp[PP_TURB_A] * aux[AX_TURB + j] + pp[PP_TURB_B] * noise_row[6 + j]
    wn = pp[PP_WIND_N] + aux[AX_TURB]
    we = pp[PP_WIND_E] + aux[AX_TURB + 1]
    wd = pp[PP_WIND_D] + aux[AX_TURB + 2]

    # The IMU samples the state at the start of the step (the specific force comes with
    # the first Runge-Kutta stage); resting on the ground it feels the ground's push.
    on_ground = aux[AX_GROUND] > 0.5
    rk4(x, volts, wn, we, wd, pp, geom, dt, work[0], work[1], work[2], work[3], work[5], f, work[6])
    if on_ground:
        f[0] = 0.0
        f[1] = 0.0
        f[2] = -pp[PP_G]
    aux[AX_GROUND] = ground_contact(x, pp, geom)

    if pp[PP_IMU_EXT] > 0.5:
        imu_sample(x, aux, pp, f, noise_row, has_noise, n, work[6], imu, imu_ix)
        return
    ag = pp[PP_GYR_ALPHA]
    aa = pp[PP_ACC_ALPHA]
    for j in range(3):
        gyro = x[9 + j] + pp[PP_GBX + j]
        acc = f[j] + pp[PP_ABX + j]
        if has_noise:
            gyro += noise_row[j]
            acc += noise_row[3 + j]
        aux[AX_GYR + j] += ag * (gyro - aux[AX_GYR + j])
        aux[AX_ACC + j] += aa * (acc - aux[AX_ACC + j])


@njit(cache=True, _nrt=False)
def estimate(cm, aux, cp, truth_x, tick_noise, has_noise, g):
    """Complementary filters for attitude, heading and altitude (Table 2.1)."""
    ts = cp[CP_TS]
    p, q, r = aux[AX_GYR], aux[AX_GYR + 1], aux[AX_GYR + 2]
    fx, fy, fz = aux[AX_ACC], aux[AX_ACC + 1], aux[AX_ACC + 2]
    phi, theta = cm[CM_ROLL], cm[CM_PITCH]
    sf, cf = math.sin(phi), math.cos(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    # Predict with the gyro through (3.8) …
    phi += ts * (p + sf * tt * q + cf * tt * r)
    theta += ts * (cf * q - sf * r)
    yaw = cm[CM_YAW] + ts * (sf * q + cf * r) / ct
    # … and pull towards the gravity direction and the heading sensor. A multirotor's
    # accelerometer feels its own accelerations as well as gravity (in a banked turn
    # about g/cos φ along its own z axis, which would pull the estimate level), so the
    # acceleration the GPS velocity shows is taken out first, as ArduPilot's DCM does.
    vn, ve = ned_velocity(truth_x)
    vd = ned_down_velocity(truth_x)
    an, ae, ad = 0.0, 0.0, 0.0
    if cm[CM_GPS_OK] > 0.5:
        a_f = cp[CP_GPS_A_ALPHA]
        cm[CM_GPS_A] += a_f * ((vn - cm[CM_GPS_V]) / ts - cm[CM_GPS_A])
        cm[CM_GPS_A + 1] += a_f * ((ve - cm[CM_GPS_V + 1]) / ts - cm[CM_GPS_A + 1])
        cm[CM_GPS_A + 2] += a_f * ((vd - cm[CM_GPS_V + 2]) / ts - cm[CM_GPS_A + 2])
        an, ae, ad = cm[CM_GPS_A], cm[CM_GPS_A + 1], cm[CM_GPS_A + 2]
    cm[CM_GPS_V], cm[CM_GPS_V + 1], cm[CM_GPS_V + 2] = vn, ve, vd
    cm[CM_GPS_OK] = 1.0
    # Body-frame acceleration with the current estimate: R_L(η̂) a_E (3.4).
    sp, cp_ = math.sin(cm[CM_YAW]), math.cos(cm[CM_YAW])
    st = math.sin(theta)
    ct = math.cos(theta)
    sf, cf = math.sin(phi), math.cos(phi)
    abx = ct * cp_ * an + ct * sp * ae - st * ad
    aby = (sf * st * cp_ - cf * sp) * an + (sf * st * sp + cf * cp_) * ae + sf * ct * ad
    abz = (cf * st * cp_ + sf * sp) * an + (cf * st * sp - sf * cp_) * ae + cf * ct * ad
    gx, gy, gz = fx - abx, fy - aby, fz - abz
    ra, pa = accel_tilt(gx, gy, gz)
    k = cp[CP_AHRS_K]
    g_rel = math.sqrt(gx * gx + gy * gy + gz * gz) / g - 1.0
    if abs(g_rel) > 0.1:
        k = 0.0  # a jolt the GPS did not see: ignore it
    phi += k * wrap_pi(ra - phi)
    theta += k * (pa - theta)
    heading = truth_x[8] + (tick_noise[1] if has_noise else 0.0)
    yaw = wrap_pi(yaw + cp[CP_MAG_K] * wrap_pi(heading - yaw))
    cm[CM_ROLL], cm[CM_PITCH], cm[CM_YAW] = wrap_pi(phi), theta, yaw

    # Vertical: earth-frame acceleration from the accelerometer, corrected by the baro.
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    a_down = -st * fx + sf * ct * fy + cf * ct * fz + g
    baro = -truth_x[2] + (tick_noise[0] if has_noise else 0.0)
    wn = cp[CP_INAV_W]
    alt = cm[CM_ALT] + ts * cm[CM_CLIMB]
    climb = cm[CM_CLIMB] - ts * a_down
    err = baro - alt
    cm[CM_ALT] = alt + 2.0 * wn * ts * err
    cm[CM_CLIMB] = climb + wn * wn * ts * err


@njit(cache=True, _nrt=False)
def control(cm, aux, cp, mixer, inp, x, pwm, rec_row, prm, alt_prm):
    """The flight software for one period: set-points by mode, cascade control, mixer.

    ``prm`` (6) and ``alt_prm`` (7) are scratch for the position and altitude loops'
    parameters, allocated once by the caller.
    """
    ts = cp[CP_TS]
    armed = inp[IN_ARMED] > 0.5
    mode = int(inp[IN_MODE])
    exc = inp[IN_EXC]
    exc_axis = int(inp[IN_EXC_AXIS])
    on_ground = aux[AX_GROUND] > 0.5
    gyro_p, gyro_q, gyro_r = aux[AX_GYR], aux[AX_GYR + 1], aux[AX_GYR + 2]
    ang_max = cp[CP_ANGLE_MAX]
    rate_max = cp[CP_RATE_MAX]
    yrate_max = cp[CP_YRATE_MAX]
    out_max = cp[CP_OUT_MAX]
    u_lim = cp[CP_THR_ULIM]

    # Pilot set-points: angle sticks and yaw-rate stick (§4.3).
    pos_scale = inp[IN_POSHOLD]
    if mode == LAND:
        # ArduCopter's LAND with a position estimate: down where the descent began, not
        # coasting on at whatever speed the vehicle had (a failsafe or an abort lands so)
        roll_cmd = 0.0
        pitch_cmd = 0.0
        pos_scale = 1.0
    elif mode == LOITER:
        roll_cmd = 0.0  # the sticks move the held position instead
        pitch_cmd = 0.0
        pos_scale = 1.0
    else:
        roll_cmd = inp[IN_ROLL] * ang_max
        pitch_cmd = inp[IN_PITCH] * ang_max
    if pos_scale > 0.0 and not on_ground:
        vn, ve = ned_velocity(x)
        prm[0] = cp[CP_POSXY_P]
        prm[1] = cp[CP_VELXY_P]
        prm[2] = cp[CP_LOIT_SPEED]
        prm[3] = cp[CP_LOIT_ANG_MAX]
        prm[4] = pos_scale
        prm[5] = 9.80665
        fwd = inp[IN_PITCH] if mode == LOITER else 0.0
        right = inp[IN_ROLL] if mode == LOITER else 0.0
        r_pos, p_pos = position_step(
            cm, CM_POS_ON, x[0], x[1], vn, ve, cm[CM_YAW], -fwd, right, prm, ts
        )
        roll_cmd += r_pos
        pitch_cmd += p_pos
    else:
        cm[CM_POS_ON] = 0.0
    yaw_cmd = inp[IN_YAW] * yrate_max
    extra_p = 0.0
    extra_q = 0.0
    extra_r = 0.0
    extra_w = 0.0
    add_p = 0.0
    add_q = 0.0
    if exc_axis == 1:
        roll_cmd += exc
    elif exc_axis == 2:
        pitch_cmd += exc
    elif exc_axis == 3 or exc_axis == 9:
        yaw_cmd += exc
    elif exc_axis == 7:
        add_p = exc
    elif exc_axis == 8:
        add_q = exc
    elif exc_axis == 10:
        extra_p = exc
    elif exc_axis == 11:
        extra_q = exc
    elif exc_axis == 12:
        extra_r = exc
    elif exc_axis == 13:
        extra_w = exc
    roll_cmd = min(max(roll_cmd, -ang_max), ang_max)
    pitch_cmd = min(max(pitch_cmd, -ang_max), ang_max)
    yaw_cmd = min(max(yaw_cmd, -yrate_max), yrate_max)

    # Outer angle loops (4.6), (4.8); yaw is rate only (4.10).
    p_des = angle_to_rate(roll_cmd, cm[CM_ROLL], cp[CP_ANG_P_R], rate_max) + add_p
    q_des = angle_to_rate(pitch_cmd, cm[CM_PITCH], cp[CP_ANG_P_P], rate_max) + add_q
    if inp[IN_RATE_ONLY] > 0.5:
        # Rate-loop tests: the excited axis's angle loop steps aside, so the rate
        # controller alone answers the rate command (what a rate-loop design predicts).
        if exc_axis == 7:
            p_des = add_p
        elif exc_axis == 8:
            q_des = add_q
    p_des = min(max(p_des, -rate_max), rate_max)
    q_des = min(max(q_des, -rate_max), rate_max)
    r_des = yaw_cmd

    # Throttle: (4.11) in STABILIZE, the altitude cascade otherwise.
    alt_prm[0] = cp[CP_THR_HOVER]
    alt_prm[1] = cp[CP_POSZ_P]
    alt_prm[2] = cp[CP_VELZ_P]
    alt_prm[3] = cp[CP_VELZ_I]
    alt_prm[4] = cp[CP_ACCZ_K]
    alt_prm[5] = cp[CP_ACCZ_MAX]
    alt_prm[6] = u_lim
    tilt_cos = math.cos(cm[CM_ROLL]) * math.cos(cm[CM_PITCH])
    alt_mode = mode == ALT_HOLD or mode == SYSTEMID or mode == LAND or mode == LOITER
    if alt_mode and int(cm[CM_LAST_MODE]) != mode and cm[CM_LAST_ARMED] > 0.5:
        # Entering altitude control in flight: hold here, continue the current throttle.
        cm[CM_ALT_TGT] = cm[CM_ALT]
        ff = (alt_prm[0] + 100.0) / max(tilt_cos, 0.5) - 100.0
        a0 = (cm[CM_LAST_UW] - ff) / max(alt_prm[4], 1e-6)
        cm[CM_ALT_I] = min(max(a0, -alt_prm[5]), alt_prm[5])
    if not alt_mode:
        u_w = throttle_map(inp[IN_THR], cp[CP_THR_EXPO], u_lim)
        cm[CM_ALT_TGT] = cm[CM_ALT]
    else:
        if mode == LAND:
            climb = -cp[CP_LAND_SPEED]
            cm[CM_ALT_TGT] = cm[CM_ALT]
        else:
            climb = climb_from_stick(inp[IN_THR], cp[CP_THR_DZ], cp[CP_SPEED_UP], cp[CP_SPEED_DN])
            tgt = cm[CM_ALT_TGT] + climb * ts
            # A leash keeps the target reachable, so a long stick input cannot wind it up.
            cm[CM_ALT_TGT] = min(max(tgt, cm[CM_ALT] - 2.0), cm[CM_ALT] + 2.0)
        if on_ground and climb <= 0.0:
            u_w = -u_lim
            cm[CM_ALT_I] = 0.0
            cm[CM_ALT_TGT] = cm[CM_ALT]
        else:
            u_w = altitude_step(
                cm, CM_ALT_I, cm[CM_ALT_TGT], climb, cm[CM_ALT], cm[CM_CLIMB], tilt_cos, alt_prm, ts
            )
    u_w = min(max(u_w + extra_w, -u_lim), u_lim)

    if armed:
        if on_ground and u_w < -0.9 * u_lim:
            # Idle on the ground: no integral wind-up against the ground.
            for a in range(3):
                cm[CM_PID0 + a * PID_SIZE] = 0.0
        k = 1.0
        if cp[CP_GS_ON] > 0.5:
            # the collective throttle the rotors run at now, 0..1 of the PWM range
            k = schedule_factor(
                (u_w + 100.0) / 200.0,
                cp[CP_GS_V],
                cp[CP_GS_THR_REF],
                cp[CP_GS_C1],
                cp[CP_GS_C2],
                cp[CP_GS_VEXP],
                cp[CP_GS_MAX],
            )
        up = rate_loop(
            cm, CM_PID0, cp[CP_RAT_RLL:CP_RAT_PIT], p_des, gyro_p, ts, out_max, extra_p, k
        )
        uq = rate_loop(
            cm,
            CM_PID0 + PID_SIZE,
            cp[CP_RAT_PIT:CP_RAT_YAW],
            q_des,
            gyro_q,
            ts,
            out_max,
            extra_q,
            k,
        )
        ur = rate_loop(
            cm,
            CM_PID0 + 2 * PID_SIZE,
            cp[CP_RAT_YAW:CP_RAT_END],
            r_des,
            gyro_r,
            ts,
            out_max,
            extra_r,
            k,
        )
        mix(mixer, up, uq, ur, u_w, pwm)
    else:
        up = 0.0
        uq = 0.0
        ur = 0.0
        u_w = -100.0
        pid_reset(cm, CM_PID0, cp[CP_RAT_RLL + RG_SPW] * p_des - gyro_p)
        pid_reset(cm, CM_PID0 + PID_SIZE, cp[CP_RAT_PIT + RG_SPW] * q_des - gyro_q)
        pid_reset(cm, CM_PID0 + 2 * PID_SIZE, cp[CP_RAT_YAW + RG_SPW] * r_des - gyro_r)
        cm[CM_ALT_I] = 0.0
        for i in range(mixer.shape[0]):
            pwm[i] = PWM_MIN
    cm[CM_LAST_MODE] = mode
    cm[CM_LAST_UW] = u_w
    cm[CM_LAST_ARMED] = 1.0 if armed else 0.0

    rec_row[R_ROLL_CMD] = roll_cmd
    rec_row[R_PITCH_CMD] = pitch_cmd
    rec_row[R_YAWRATE_CMD] = yaw_cmd
    rec_row[R_ROLL] = cm[CM_ROLL]
    rec_row[R_PITCH] = cm[CM_PITCH]
    rec_row[R_YAW] = cm[CM_YAW]
    rec_row[R_PDES] = p_des
    rec_row[R_PDES + 1] = q_des
    rec_row[R_PDES + 2] = r_des
    rec_row[R_P] = gyro_p
    rec_row[R_P + 1] = gyro_q
    rec_row[R_P + 2] = gyro_r
    rec_row[R_UP] = up
    rec_row[R_UQ] = uq
    rec_row[R_UR] = ur
    rec_row[R_UW] = u_w
    rec_row[R_AX] = aux[AX_ACC]
    rec_row[R_AX + 1] = aux[AX_ACC + 1]
    rec_row[R_AX + 2] = aux[AX_ACC + 2]
    rec_row[R_ALT] = cm[CM_ALT]
    rec_row[R_CLIMB] = cm[CM_CLIMB]
    rec_row[R_ALT_TGT] = cm[CM_ALT_TGT]
    rec_row[R_EXC] = exc


@njit(cache=True, _nrt=False)
def ned_velocity(x):
    """North and east velocity from the body velocity, R_Lᵀ V of (3.34a)."""
    sf, cf = math.sin(x[6]), math.cos(x[6])
    st, ct = math.sin(x[7]), math.cos(x[7])
    sp, cp = math.sin(x[8]), math.cos(x[8])
    u, v, w = x[3], x[4], x[5]
    vn = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w
    ve = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
    return vn, ve


@njit(cache=True, _nrt=False)
def ned_down_velocity(x):
    """Down velocity from the body velocity, third row of R_Lᵀ V (3.36c)."""
    sf, cf = math.sin(x[6]), math.cos(x[6])
    st, ct = math.sin(x[7]), math.cos(x[7])
    return -st * x[3] + sf * ct * x[4] + cf * ct * x[5]


@njit(cache=True, _nrt=False)
def record_truth(x, aux, pwm, pp, geom, rec_row):
    """Simulation truth at the start of the period: position, NED velocity, attitude."""
    rec_row[R_TRUTH + 0] = x[0]
    rec_row[R_TRUTH + 1] = x[1]
    rec_row[R_TRUTH + 2] = x[2]
    rec_row[R_TRUTH + 3], rec_row[R_TRUTH + 4] = ned_velocity(x)
    rec_row[R_TRUTH + 5] = ned_down_velocity(x)
    for j in range(6):
        rec_row[R_TRUTH + 6 + j] = x[6 + j]
    n = geom.shape[1]
    thrust = 0.0
    for i in range(n):
        rec_row[R_PWM + i] = pwm[i]
        rec_row[R_OMEGA + i] = x[12 + i]
        thrust += pp[PP_KT] * x[12 + i] * x[12 + i]
    rec_row[R_GROUND] = aux[AX_GROUND]
    rec_row[R_THRUST] = thrust


@njit(cache=True)
def run(x, aux, ring, cm, pp, cp, geom, mixer, inputs, fast_noise, tick_noise, rec, imu):
    """Advance ``inputs.shape[0]`` control periods; one row of ``rec`` per period.

    ``fast_noise`` has ``nsub`` rows per period (or none: noise off), ``tick_noise`` one;
    ``imu`` receives ``nsub`` rows of :data:`~sitl.fast.layout.N_IMU` per period (the IMU
    record, ``PP_IMU_REC``) or has none.
    """
    n_ticks = inputs.shape[0]
    nsub = int(pp[PP_NSUB])
    n = geom.shape[1]
    has_noise = fast_noise.shape[0] > 0
    work = np.zeros((7, x.shape[0]))
    f = np.zeros(3)
    pwm = np.empty(n)
    dummy = np.zeros(9)
    dummy_tick = np.zeros(2)
    prm = np.empty(6)
    alt_prm = np.empty(7)
    g = pp[PP_G]
    for k in range(n_ticks):
        tn = tick_noise[k] if has_noise else dummy_tick
        estimate(cm, aux, cp, x, tn, has_noise, g)
        control(cm, aux, cp, mixer, inputs[k], x, pwm, rec[k], prm, alt_prm)
        record_truth(x, aux, pwm, pp, geom, rec[k])
        if pp[PP_HN_ON] > 0.5:
            # The notch follows the throttle out (0..1 of the PWM range) or the rotors once
            # per loop, as ArduCopter's dynamic notch update in its main loop.
            thr = min(max((rec[k, R_UW] + 100.0) / 200.0, 0.0), 1.0)
            notch_update(aux, pp, notch_fundamental(pp, thr, mean_rotor_speed(x, n)))
        for s in range(nsub):
            row = fast_noise[k * nsub + s] if has_noise else dummy
            physics_step(x, aux, ring, pwm, pp, geom, row, has_noise, work, f, imu, k * nsub + s)
