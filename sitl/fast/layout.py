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
PP_SIZE = 33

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
CP_SIZE = CP_RAT_END + 20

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
AX_SIZE = AX_RING_IX + 1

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
