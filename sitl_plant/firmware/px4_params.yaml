# The emulated firmware's parameters under PX4's names: default, range, whether integer, what it
# is (sitl_plant/firmware/params.py reads it). Gains follow PX4's units: rate-loop gains give a
# normalised torque (1 = the airframe's largest moment about that axis at hover thrust) per
# rad/s; attitude gains give rad/s per rad; position gains (m/s per m) and velocity gains
# (m/s² per m/s). Values are PX4 v1.14 defaults unless noted.
MC_ROLLRATE_P: {default: 0.15, min: 0.01, max: 1.5, description: "roll rate P"}
MC_ROLLRATE_I: {default: 0.2, min: 0.0, max: 3.0, description: "roll rate I"}
MC_ROLLRATE_D: {default: 0.003, min: 0.0, max: 0.03, description: "roll rate D"}
MC_PITCHRATE_P: {default: 0.15, min: 0.01, max: 1.5, description: "pitch rate P"}
MC_PITCHRATE_I: {default: 0.2, min: 0.0, max: 3.0, description: "pitch rate I"}
MC_PITCHRATE_D: {default: 0.003, min: 0.0, max: 0.03, description: "pitch rate D"}
MC_YAWRATE_P: {default: 0.2, min: 0.0, max: 1.5, description: "yaw rate P"}
MC_YAWRATE_I: {default: 0.1, min: 0.0, max: 1.5, description: "yaw rate I"}
MC_YAWRATE_D: {default: 0.0, min: 0.0, max: 0.03, description: "yaw rate D"}
MC_ROLLRATE_FF: {default: 0.0, min: 0.0, max: 0.5, description: "roll rate feed-forward"}
MC_PITCHRATE_FF: {default: 0.0, min: 0.0, max: 0.5, description: "pitch rate feed-forward"}
MC_YAWRATE_FF: {default: 0.0, min: 0.0, max: 0.5, description: "yaw rate feed-forward"}
MC_ROLLRATE_K: {default: 1.0, min: 0.01, max: 5.0, description: "roll rate P, I and D scale"}
MC_PITCHRATE_K: {default: 1.0, min: 0.01, max: 5.0, description: "pitch rate P, I and D scale"}
MC_YAWRATE_K: {default: 1.0, min: 0.01, max: 5.0, description: "yaw rate P, I and D scale"}
MC_RR_INT_LIM: {default: 0.3, min: 0.0, max: 1.0, description: "roll rate integrator limit"}
MC_PR_INT_LIM: {default: 0.3, min: 0.0, max: 1.0, description: "pitch rate integrator limit"}
MC_YR_INT_LIM: {default: 0.3, min: 0.0, max: 1.0, description: "yaw rate integrator limit"}
MC_ROLL_P: {default: 6.5, min: 0.0, max: 12.0, description: "roll P (rad/s per rad)"}
MC_PITCH_P: {default: 6.5, min: 0.0, max: 12.0, description: "pitch P"}
MC_YAW_P: {default: 2.8, min: 0.0, max: 5.0, description: "yaw P"}
MC_ROLLRATE_MAX: {default: 220.0, min: 0.0, max: 1800.0, description: "deg/s"}
MC_PITCHRATE_MAX: {default: 220.0, min: 0.0, max: 1800.0, description: "deg/s"}
MC_YAWRATE_MAX: {default: 200.0, min: 0.0, max: 1800.0, description: "deg/s"}
MPC_XY_P: {default: 0.95, min: 0.0, max: 2.0, description: "horizontal position P"}
MPC_Z_P: {default: 1.0, min: 0.1, max: 1.5, description: "vertical position P"}
MPC_XY_VEL_P_ACC: {default: 1.8, min: 1.2, max: 5.0, description: "horizontal velocity P"}
MPC_XY_VEL_I_ACC: {default: 0.4, min: 0.0, max: 60.0, description: "horizontal velocity I"}
MPC_XY_VEL_D_ACC: {default: 0.2, min: 0.1, max: 2.0, description: "horizontal velocity D"}
MPC_Z_VEL_P_ACC: {default: 4.0, min: 2.0, max: 15.0, description: "vertical velocity P"}
MPC_Z_VEL_I_ACC: {default: 2.0, min: 0.2, max: 3.0, description: "vertical velocity I"}
MPC_Z_VEL_D_ACC: {default: 0.0, min: 0.0, max: 2.0, description: "vertical velocity D"}
MPC_VELD_LP: {default: 5.0, min: 0.0, max: 10.0, description: "velocity derivative low-pass cut-off, Hz"}
MPC_XY_VEL_MAX: {default: 12.0, min: 0.0, max: 20.0, description: "m/s"}
MPC_Z_VEL_MAX_UP: {default: 3.0, min: 0.5, max: 8.0, description: "m/s"}
MPC_Z_VEL_MAX_DN: {default: 1.5, min: 0.5, max: 4.0, description: "m/s"}
MPC_TILTMAX_AIR: {default: 45.0, min: 20.0, max: 89.0, description: "deg"}
MPC_THR_HOVER: {default: 0.5, min: 0.1, max: 0.8, description: "normalised hover thrust"}
MPC_THR_MIN: {default: 0.12, min: 0.05, max: 1.0, description: "normalised"}
MPC_THR_MAX: {default: 1.0, min: 0.0, max: 1.0, description: "normalised"}
MPC_TKO_SPEED: {default: 1.5, min: 1.0, max: 5.0, description: "take-off climb m/s"}
MPC_LAND_SPEED: {default: 0.7, min: 0.6, max: 3.0, description: "landing descent m/s"}
MIS_TAKEOFF_ALT: {default: 2.5, min: 0.0, max: 100.0, description: "m above home"}
MPC_YAWRAUTO_MAX: {default: 45.0, min: 0.0, max: 360.0, description: "auto yaw rate limit, deg/s"}
MPC_YAWRAUTO_ACC: {default: 60.0, min: 5.0, max: 360.0, description: "auto yaw acceleration limit, deg/s^2"}
MPC_YAW_MODE: {default: 0, min: 0, max: 2, integer: true, description: "auto heading: 0 toward waypoint, 1 toward home, 2 away from home"}
MPC_XY_CRUISE: {default: 5.0, min: 3.0, max: 20.0, description: "mission cruise speed, m/s"}
NAV_ACC_RAD: {default: 10.0, min: 0.05, max: 200.0, description: "waypoint acceptance radius, m (an item's own wins)"}
NAV_MC_ALT_RAD: {default: 0.8, min: 0.05, max: 200.0, description: "altitude acceptance, m"}
RTL_RETURN_ALT: {default: 60.0, min: 0.0, max: 150.0, description: "return altitude above home, m"}
COM_OF_LOSS_T: {default: 1.0, min: 0.0, max: 60.0, description: "offboard loss timeout, s"}
COM_OBL_RC_ACT: {default: 5, min: 0, max: 7, integer: true, description: "offboard loss action: 0 position, 4 land, 5 hold"}
COM_DISARM_LAND: {default: 2.0, min: -1.0, max: 20.0, description: "s on ground before disarm"}
# The pack: the vehicle's defaults (FirmwareCore.default_params) fit its airframe.
BAT1_N_CELLS: {default: 3, min: 1, max: 14, integer: true, description: "cells in series"}
BAT1_CAPACITY: {default: 5000.0, min: 1.0, max: 100000.0, description: "mAh"}
BAT1_R_INTERNAL: {default: -1.0, min: -1.0, max: 0.2, description: "pack internal resistance, ohm (-1: from capacity)"}
BAT1_V_CHARGED: {default: 4.05, min: 3.6, max: 4.4, description: "full cell voltage under load, V"}
BAT1_V_EMPTY: {default: 3.5, min: 2.5, max: 4.0, description: "empty cell voltage under load, V"}
BAT_LOW_THR: {default: 0.15, min: 0.12, max: 0.5, description: "low battery, fraction remaining"}
BAT_CRIT_THR: {default: 0.07, min: 0.05, max: 0.25, description: "critical battery, fraction"}
COM_LOW_BAT_ACT: {default: 0, min: 0, max: 3, integer: true, description: "battery failsafe: 0 warn, 2 land at critical, 3 return at critical"}
MC_BAT_SCALE_EN: {default: 0, min: 0, max: 1, integer: true, description: "scale thrust and torque by battery voltage"}
