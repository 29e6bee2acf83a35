"""Index layout of the flat arrays the fast kernel works on.

The kernel keeps all state in float64 arrays so one compiled call can advance many control
periods without touching Python objects; these constants name the slots.
"""

from sitl.flight import rate_gains

MAX_ROTORS = 8
DELAY_RING = 128  # physics steps of propulsion delay the ring buffer can hold

# --- plant parameters (pp) -------------------------------------------------------------
(
    PP_MASS,
    PP_IXX,
    PP_IYY,
    PP_IZZ,
    PP_G,
    PP_KT,
    PP_KQ,
    PP_KV,
    PP_KTM,
    PP_RES,
    PP_IP,
    PP_ESC_SCALE,
    PP_ESC_ALPHA,
    PP_DRAG_T,
    PP_DRAG_R,
    PP_FLAP_K,
    PP_FLAP_H,
    PP_WIND_N,
    PP_WIND_E,
    PP_WIND_D,
    PP_TURB_A,
    PP_TURB_B,
    PP_GYR_ALPHA,
    PP_ACC_ALPHA,
    PP_DT,
    PP_NSUB,
    PP_DELAY,
    PP_GBX,
    PP_GBY,
    PP_GBZ,
    PP_ABX,
    PP_ABY,
    PP_ABZ,
) = range(33)
# The IMU's vibration and onboard filters (sitl.imu); all zero with them off.
PP_IMU_EXT = 33  # 1: the IMU runs sitl.fast.imu's path (vibration, notch, low-pass form, log)
PP_IMU_REC = 34  # 1: every IMU sample is recorded (pre- and post-filter gyro)
PP_VIB_ON = 35  # 1: vibration on the IMU
PP_VIB_W2INV = 36  # 1 / (full rotor speed)², the amplitudes' scale
PP_VIB_ACC = 37  # accelerometer vibration per gyro vibration, m/s² per rad/s
VIB_HARMONICS = 8  # harmonics of the rotor rate the vibration may have
PP_VIB_AMP = 38  # gyro amplitude per harmonic at full rotor speed, rad/s (8)
PP_VIB_COS = PP_VIB_AMP + VIB_HARMONICS  # cos of each axis's phase per harmonic (3 × 8)
PP_VIB_SIN = PP_VIB_COS + 3 * VIB_HARMONICS  # sin of the same (3 × 8)
PP_RES_AMP = PP_VIB_SIN + 3 * VIB_HARMONICS  # frame resonance amplitude at full speed, rad/s
PP_RES_W = PP_RES_AMP + 1  # frame resonance per axis, rad/s (3; 0 off)
PP_LPF_ORD = PP_RES_W + 3  # gyro low-pass order: 1 (first order) or 2 (LowPassFilter2p)
PP_LPF_B0 = PP_LPF_ORD + 1  # LowPassFilter2p coefficients b0, a1, a2 (b1 = 2 b0, b2 = b0)
PP_LPF_A1 = PP_LPF_B0 + 1
PP_LPF_A2 = PP_LPF_B0 + 2
PP_HN_ON = PP_LPF_B0 + 3  # harmonic notch enabled
PP_HN_MODE = PP_HN_ON + 1  # 0 fixed, 1 throttle, 2 and 3 rotor speed
PP_HN_FREQ = PP_HN_ON + 2  # Hz
PP_HN_REF = PP_HN_ON + 3
PP_HN_FMRAT = PP_HN_ON + 4
PP_HN_A = PP_HN_ON + 5  # A and Q of every notch, from INS_HNTCH_FREQ, _BW, _ATT
PP_HN_Q = PP_HN_ON + 6
PP_HN_HMNCS = PP_HN_ON + 7  # harmonic bit mask
PP_IMU_HZ = PP_HN_ON + 8  # IMU sample rate (the physics rate), Hz
PP_SIZE = PP_IMU_HZ + 1

# --- controller parameters (cp) --------------------------------------------------------
(CP_TS, CP_ANG_P_R, CP_ANG_P_P, CP_ANGLE_MAX, CP_RATE_MAX, CP_YRATE_MAX, CP_OUT_MAX) = range(7)
# One block of rate gains per axis (roll, pitch, yaw), each laid out as sitl.flight.rate_gains.
CP_RAT0 = 7
(CP_RAT_RLL, CP_RAT_PIT, CP_RAT_YAW) = (CP_RAT0 + a * rate_gains.RG_SIZE for a in range(3))
CP_RAT_END = CP_RAT0 + len(rate_gains.AXES) * rate_gains.RG_SIZE
(
    CP_THR_EXPO,
    CP_THR_ULIM,
    CP_THR_HOVER,
    CP_THR_DZ,
    CP_SPEED_UP,
    CP_SPEED_DN,
    CP_POSZ_P,
    CP_VELZ_P,
    CP_VELZ_I,
    CP_ACCZ_K,
    CP_ACCZ_MAX,
    CP_LAND_SPEED,
    CP_AHRS_K,
    CP_MAG_K,
    CP_INAV_W,
    CP_POSXY_P,
    CP_VELXY_P,
    CP_LOIT_SPEED,
    CP_LOIT_ANG_MAX,
    CP_GPS_A_ALPHA,
) = range(CP_RAT_END, CP_RAT_END + 20)
# The rate loops' gain schedule (sitl.flight.schedule): on, the reference throttle, the
# battery's voltage over the reference's, c1, c2, the voltage's exponent, the limit.
(
    CP_GS_ON,
    CP_GS_THR_REF,
    CP_GS_V,
    CP_GS_C1,
    CP_GS_C2,
    CP_GS_VEXP,
    CP_GS_MAX,
) = range(CP_RAT_END + 20, CP_RAT_END + 27)
CP_SIZE = CP_RAT_END + 27

# --- controller memory (cm) ------------------------------------------------------------
CM_PID0 = 0  # 3 PIDs × 3
CM_ALT_I = 9
CM_ALT_TGT = 10
(CM_ROLL, CM_PITCH, CM_YAW) = (11, 12, 13)
(CM_ALT, CM_CLIMB) = (14, 15)
CM_LAST_MODE = 16
CM_LAST_UW = 17
CM_LAST_ARMED = 18
(CM_POS_ON, CM_POS_TGT_N, CM_POS_TGT_E) = (19, 20, 21)
CM_GPS_V = 22  # previous GPS velocity N, E, D (3)
CM_GPS_A = 25  # filtered GPS acceleration N, E, D (3)
CM_GPS_OK = 28  # 1 once a previous velocity exists
CM_SIZE = 29

# --- physics auxiliary state (aux) -----------------------------------------------------
AX_ESC_V = 0  # MAX_ROTORS motor voltages after the ESC lag
AX_TURB = AX_ESC_V + MAX_ROTORS  # turbulence NED (3)
AX_GYR = AX_TURB + 3  # filtered gyro (3)
AX_ACC = AX_GYR + 3  # filtered accelerometer (3)
AX_GROUND = AX_ACC + 3  # 1 while resting on the ground
AX_RING_IX = AX_GROUND + 1  # write index of the delay ring
AX_VIB_PHI = AX_RING_IX + 1  # phase of the rotor fundamental (rad)
AX_RES_PHI = AX_VIB_PHI + 1  # phase of the frame resonance per axis (3)
AX_IMU_INIT = AX_RES_PHI + 3  # 1 once the onboard filters have seen their first sample
AX_LPF2 = AX_IMU_INIT + 1  # LowPassFilter2p delay elements, 2 per axis (6)
AX_RAW = AX_LPF2 + 6  # last pre-filter gyro sample (3)
NOTCH_MAX = 6  # notches of the harmonic notch, at most (ArduPilot's allocation)
# Per notch: its centre (Hz, 0 before its first start), whether it runs (1) and is set up
# (1: ArduPilot's "initialised"), b0 b1 b2 a0_inv a1 a2, then per axis x1 x2 y1 y2.
NOTCH_CENTRE, NOTCH_ON, NOTCH_INIT, NOTCH_COEF, NOTCH_HIST = 0, 1, 2, 3, 9
NOTCH_STRIDE = NOTCH_HIST + 3 * 4
AX_NOTCH = AX_RAW + 3
AX_SIZE = AX_NOTCH + NOTCH_MAX * NOTCH_STRIDE

# --- inputs per control tick (inputs[k, :]) ---------------------------------------------
(
    IN_ROLL,
    IN_PITCH,
    IN_THR,
    IN_YAW,
    IN_MODE,
    IN_ARMED,
    IN_EXC,
    IN_EXC_AXIS,
    IN_POSHOLD,
    IN_RATE_ONLY,
) = range(10)
IN_SIZE = 10

# --- noise per physics step and per tick -------------------------------------------------
N_FAST = 9  # gyro xyz, accel xyz (already scaled), turbulence xyz (unit variance)
N_TICK = 2  # baro (m), heading (rad), already scaled
N_IMU = 6  # per recorded IMU sample: pre-filter gyro xyz, post-filter gyro xyz (rad/s)

# --- record per control tick (rec[k, :]) ------------------------------------------------
(
    R_ROLL_CMD,
    R_PITCH_CMD,
    R_YAWRATE_CMD,
    R_ROLL,
    R_PITCH,
    R_YAW,
    R_PDES,
    R_QDES,
    R_RDES,
    R_P,
    R_Q,
    R_R,
    R_UP,
    R_UQ,
    R_UR,
    R_UW,
    R_AX,
    R_AY,
    R_AZ,
    R_ALT,
    R_CLIMB,
    R_ALT_TGT,
    R_EXC,
) = range(23)
R_TRUTH = 23  # x y z, vn ve vd, φ θ ψ, p q r (12)
R_PWM = R_TRUTH + 12  # MAX_ROTORS
R_OMEGA = R_PWM + MAX_ROTORS  # MAX_ROTORS
R_GROUND = R_OMEGA + MAX_ROTORS
R_THRUST = R_GROUND + 1
R_SIZE = R_THRUST + 1
