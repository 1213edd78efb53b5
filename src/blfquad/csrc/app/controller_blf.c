/*
 * controller_blf.c - blfquad's robust BLF law as the Crazyflie's out-of-tree controller.
 *
 * The firmware (CONFIG_CONTROLLER_OOT=y, the app's app-config) calls controllerOutOfTree()
 * from its stabilizer loop at RATE_MAIN_LOOP (1 kHz) with the estimator's state, the IMU's
 * sensors and the commander's setpoint; this file turns them into the law's records
 * (blf_records.h), steps blf_step() (blf_law.c) every BLF_RATE tick, and returns the wrench in
 * controlModeForceTorque (thrust N, torques N m), which the firmware's power distribution
 * turns into motor commands.  The parameters start at the values blfquad designed
 * (blf_gains.h, written by `blfquad crazyflie-app`) and are firmware parameters (group
 * "blf"), so a client can read and change them; controllerOutOfTreeTest() refuses
 * parameters the law does not fly.
 *
 * Frames and units: the firmware's world frame is ENU-like (z up) and its body frame x
 * forward, y left, z up, as blfquad's; its quaternion is (x, y, z, w), the law's (w, x, y,
 * z); its gyro reads deg/s and the setpoint's yaw is in deg: converted below.
 *
 * This file is blfquad's; it includes the firmware's headers and is built inside the
 * firmware (GPL-3.0) by the firmware's build system.
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>

#include "controller.h"
#include "log.h"
#include "param.h"
#include "stabilizer_types.h"

#include "blf_gains.h"
#include "blf_law.h"

#ifndef BLF_RATE
#define BLF_RATE RATE_MAIN_LOOP /* Hz: the law's rate, a divisor of the 1 kHz main loop */
#endif

#define DEG_TO_RAD 0.017453292519943295f

static blf_params_t blfParams = BLF_GAINS_INIT;
static blf_memory_t blfMemory;
static blf_error_t blfError;
static blf_command_t blfCommand;
static uint8_t blfStatus; /* what blf_check_params said at the last test: 0 is flying */

void controllerOutOfTreeInit(void)
{
    blf_reset(&blfMemory);
    blfStatus = (uint8_t)blf_check_params(&blfParams);
}

bool controllerOutOfTreeTest(void)
{
    blfStatus = (uint8_t)blf_check_params(&blfParams);
    return blfStatus == BLF_OK;
}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t tick)
{
    control->controlMode = controlModeForceTorque;
    if (!RATE_DO_EXECUTE(BLF_RATE, tick))
        return; /* the last command holds until the next step */

    /* no position setpoint (e.g. the motors stopped): no thrust, and the next flight starts
     * its command filter afresh */
    if (setpoint->mode.z == modeDisable || blfStatus != BLF_OK) {
        blf_reset(&blfMemory);
        control->thrustSi = 0.0f;
        control->torqueX = control->torqueY = control->torqueZ = 0.0f;
        return;
    }

    blf_measurement_t y;
    y.pos[0] = state->position.x;
    y.pos[1] = state->position.y;
    y.pos[2] = state->position.z;
    y.vel[0] = state->velocity.x;
    y.vel[1] = state->velocity.y;
    y.vel[2] = state->velocity.z;
    y.quat[0] = state->attitudeQuaternion.w;
    y.quat[1] = state->attitudeQuaternion.x;
    y.quat[2] = state->attitudeQuaternion.y;
    y.quat[3] = state->attitudeQuaternion.z;
    y.omega[0] = sensors->gyro.x * DEG_TO_RAD;
    y.omega[1] = sensors->gyro.y * DEG_TO_RAD;
    y.omega[2] = sensors->gyro.z * DEG_TO_RAD;

    blf_reference_t r = {0};
    r.pos[0] = setpoint->position.x;
    r.pos[1] = setpoint->position.y;
    r.pos[2] = setpoint->position.z;
    r.vel[0] = setpoint->velocity.x;
    r.vel[1] = setpoint->velocity.y;
    r.vel[2] = setpoint->velocity.z;
    r.acc[0] = setpoint->acceleration.x;
    r.acc[1] = setpoint->acceleration.y;
    r.acc[2] = setpoint->acceleration.z;
    r.jerk[0] = setpoint->jerk.x;
    r.jerk[1] = setpoint->jerk.y;
    r.jerk[2] = setpoint->jerk.z;
    r.yaw = setpoint->attitude.yaw * DEG_TO_RAD;
    r.yaw_rate = setpoint->attitudeRate.yaw * DEG_TO_RAD;

    blf_step(&blfParams, &blfMemory, 1.0f / (float)BLF_RATE, &y, &r, &blfCommand, &blfError);

    /* rotors push only: a negative collective thrust is delivered as none */
    control->thrustSi = blfCommand.thrust > 0.0f ? blfCommand.thrust : 0.0f;
    control->torqueX = blfCommand.moment[0];
    control->torqueY = blfCommand.moment[1];
    control->torqueZ = blfCommand.moment[2];
}

/* The barriered errors of the last step (for a host test harness; the log group below is the
 * firmware's way to read them). */
const blf_error_t *controllerBlfError(void);
const blf_error_t *controllerBlfError(void) { return &blfError; }

/* The law's bounds and gains, readable and settable from a client (cfclient, cflib). */
PARAM_GROUP_START(blf)
PARAM_ADD(PARAM_FLOAT, kp_x, &blfParams.k_p[0])
PARAM_ADD(PARAM_FLOAT, kp_y, &blfParams.k_p[1])
PARAM_ADD(PARAM_FLOAT, kp_z, &blfParams.k_p[2])
PARAM_ADD(PARAM_FLOAT, kq_x, &blfParams.k_q[0])
PARAM_ADD(PARAM_FLOAT, kq_y, &blfParams.k_q[1])
PARAM_ADD(PARAM_FLOAT, kq_z, &blfParams.k_q[2])
PARAM_ADD(PARAM_FLOAT, l1p_xy, &blfParams.lambda1_p[0])
PARAM_ADD(PARAM_FLOAT, l1p_z, &blfParams.lambda1_p[2])
PARAM_ADD(PARAM_FLOAT, l2p_xy, &blfParams.lambda2_p[0])
PARAM_ADD(PARAM_FLOAT, l2p_z, &blfParams.lambda2_p[2])
PARAM_ADD(PARAM_FLOAT, l1q_xy, &blfParams.lambda1_q[0])
PARAM_ADD(PARAM_FLOAT, l1q_z, &blfParams.lambda1_q[2])
PARAM_ADD(PARAM_FLOAT, l2q_xy, &blfParams.lambda2_q[0])
PARAM_ADD(PARAM_FLOAT, l2q_z, &blfParams.lambda2_q[2])
PARAM_ADD(PARAM_FLOAT, mass, &blfParams.mass)
PARAM_ADD(PARAM_FLOAT, eps_p, &blfParams.eps_p)
PARAM_ADD(PARAM_FLOAT, eps_q, &blfParams.eps_q)
PARAM_ADD(PARAM_FLOAT, E_p, &blfParams.E_p)
PARAM_ADD(PARAM_FLOAT, E_q, &blfParams.E_q)
PARAM_ADD(PARAM_UINT8 | PARAM_RONLY, status, &blfStatus)
PARAM_GROUP_STOP(blf)

/* The barriered errors, to see in flight how close each is to its bound. */
LOG_GROUP_START(blf)
LOG_ADD(LOG_FLOAT, ex, &blfError.pos[0])
LOG_ADD(LOG_FLOAT, ey, &blfError.pos[1])
LOG_ADD(LOG_FLOAT, ez, &blfError.pos[2])
LOG_ADD(LOG_FLOAT, eroll, &blfError.att[0])
LOG_ADD(LOG_FLOAT, epitch, &blfError.att[1])
LOG_ADD(LOG_FLOAT, eyaw, &blfError.att[2])
LOG_ADD(LOG_FLOAT, thrust, &blfCommand.thrust)
LOG_GROUP_STOP(blf)
