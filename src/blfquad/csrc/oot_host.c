/*
 * oot_host.c - the Crazyflie app's controller (app/controller_blf.c) on the host, through the
 * firmware's own entry point controllerOutOfTree() and its own structs (the firmware's
 * headers, compiled with UNIT_TEST_MODE).
 *
 * blfquad flies it (blfquad.adapters.crazyflie_app): each step fills state_t, sensorData_t
 * and setpoint_t the way the firmware's stabilizer hands them over (position and velocity from
 * the estimator, the quaternion as (x, y, z, w), the gyro in deg/s, the legacy attitude in deg
 * with the pitch inverted, the setpoint in absolute position mode with its yaw in deg) and
 * reads the wrench back from control_t, so the path tested is the one that is flashed.  Test
 * support, not part of the app.
 */
#include <math.h>
#include <string.h>

#include "controller.h"
#include "stabilizer_types.h"

#include "blf_convert.h"
#include "blf_records.h"

#define RAD_TO_DEG 57.29577951f

static control_t control;

/* controllerOutOfTreeInit() then controllerOutOfTreeTest(), as the firmware does at start-up:
 * 1 when the app will fly. */
int oot_host_init(void)
{
    memset(&control, 0, sizeof(control));
    controllerOutOfTreeInit();
    return controllerOutOfTreeTest() ? 1 : 0;
}

/* The app's last barriered errors (position, attitude, z_2p, z_2q). */
const blf_error_t *controllerBlfError(void);

/* One stabilizer tick (tick 0 starts a flight: the firmware's start-up first): y the
 * measurement, r the reference (blfquad's records); out the wrench u, the error e (n_e). */
void oot_host_step(unsigned tick, const double *y, const double *r, double *u, double *e,
                   long n_e)
{
    if (tick == 0)
        oot_host_init();
    blf_measurement_t ym;
    blf_reference_t rm;
    blf_narrow(y, &ym, sizeof(ym) / sizeof(float));
    blf_narrow(r, &rm, sizeof(rm) / sizeof(float));
    state_t state;
    sensorData_t sensors;
    setpoint_t setpoint;
    memset(&state, 0, sizeof(state));
    memset(&sensors, 0, sizeof(sensors));
    memset(&setpoint, 0, sizeof(setpoint));
    state.position.x = ym.pos[0];
    state.position.y = ym.pos[1];
    state.position.z = ym.pos[2];
    state.velocity.x = ym.vel[0];
    state.velocity.y = ym.vel[1];
    state.velocity.z = ym.vel[2];
    float qw = ym.quat[0], qx = ym.quat[1], qy = ym.quat[2], qz = ym.quat[3];
    state.attitudeQuaternion.w = qw;
    state.attitudeQuaternion.x = qx;
    state.attitudeQuaternion.y = qy;
    state.attitudeQuaternion.z = qz;
    /* the estimator's legacy Euler angles (deg, pitch inverted), as the estimators fill them */
    state.attitude.roll = RAD_TO_DEG * atan2f(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy));
    state.attitude.pitch = -RAD_TO_DEG * asinf(fmaxf(-1.0f, fminf(1.0f, 2 * (qw * qy - qx * qz))));
    state.attitude.yaw = RAD_TO_DEG * atan2f(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz));
    sensors.gyro.x = RAD_TO_DEG * ym.omega[0];
    sensors.gyro.y = RAD_TO_DEG * ym.omega[1];
    sensors.gyro.z = RAD_TO_DEG * ym.omega[2];
    sensors.acc.z = 1.0f;
    setpoint.mode.x = setpoint.mode.y = setpoint.mode.z = modeAbs;
    setpoint.mode.yaw = modeAbs;
    setpoint.position.x = rm.pos[0];
    setpoint.position.y = rm.pos[1];
    setpoint.position.z = rm.pos[2];
    setpoint.velocity.x = rm.vel[0];
    setpoint.velocity.y = rm.vel[1];
    setpoint.velocity.z = rm.vel[2];
    setpoint.acceleration.x = rm.acc[0];
    setpoint.acceleration.y = rm.acc[1];
    setpoint.acceleration.z = rm.acc[2];
    setpoint.jerk.x = rm.jerk[0];
    setpoint.jerk.y = rm.jerk[1];
    setpoint.jerk.z = rm.jerk[2];
    setpoint.attitude.yaw = RAD_TO_DEG * rm.yaw;
    setpoint.attitudeRate.yaw = RAD_TO_DEG * rm.yaw_rate;
    controllerOutOfTree(&control, &setpoint, &sensors, &state, (stabilizerStep_t)tick);
    blf_command_t um = {control.thrustSi, {control.torqueX, control.torqueY, control.torqueZ}};
    blf_widen(&um, u, sizeof(um) / sizeof(float));
    unsigned ne = sizeof(blf_error_t) / sizeof(float);
    blf_widen(controllerBlfError(), e, n_e < (long)ne ? (unsigned)n_e : ne);
}
