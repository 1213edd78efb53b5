/*
 * blf_law.h - the robust BLF laws of blfquad (thesis ch. 3 RSB, ch. 4 full-state BLF, their
 * SMC twin and the nominal laws) in dependency-free C99, single precision.
 *
 * The arithmetic is blfquad.controllers.robust.robust_step's, line for line, in float; the
 * records (parameters, memory, measurement, reference, command, error) are the structs of
 * blf_records.h, generated from the same declarations (blfquad.layout) that the compiled law
 * reads, so a parameter vector blfquad packs (RobustGains.pack, Controller.params) is the
 * params struct element for element.  No heap, no globals, fixed-size state: one
 * blf_memory_t per vehicle.
 *
 * Licence: the same as blfquad's (this file is blfquad's own code, not the firmware's).
 */
#ifndef BLF_LAW_H
#define BLF_LAW_H

#include "blf_records.h"

#ifdef __cplusplus
extern "C" {
#endif

#define BLF_MODE_SMC 0
#define BLF_MODE_RSB 1
#define BLF_MODE_FULL_STATE 2

/* What blf_check_params returns. */
#define BLF_OK 0
#define BLF_BAD_MODE 1          /* mode is not 0, 1 or 2 */
#define BLF_NO_FUNNEL 2         /* funnel bounds are not ported to C */
#define BLF_NO_ADAPTATION 3     /* the adaptive switching gain is not ported to C */
#define BLF_BAD_VALUE 4         /* a bound, mass, inertia or filter value is not finite and > 0 */

/* BLF_OK when the C law flies these parameters as the compiled law does, else the reason. */
int blf_check_params(const blf_params_t *p);

/* Forget the memory (a new flight): the first step starts the command filter at rest. */
void blf_reset(blf_memory_t *m);

/*
 * One control step, dt (s) after the previous one (ignored on a flight's first step): reads
 * the measurement y and reference r, updates the memory m, writes the wrench command u
 * (thrust N along body z, body moments N m) and the tracking error e (position, attitude,
 * then z_2p, z_2q).  The parameters must have passed blf_check_params.  The law takes the
 * interval rather than the time (the compiled law's t − t_prev) because float32 time loses
 * the interval's digits as a flight goes on: at 30 s its ulp is 2 µs, 0.2 % of a 1 kHz step.
 * m->t then counts the time since the first step.
 */
void blf_step(const blf_params_t *p, blf_memory_t *m, float dt, const blf_measurement_t *y,
              const blf_reference_t *r, blf_command_t *u, blf_error_t *e);

#ifdef __cplusplus
}
#endif

#endif /* BLF_LAW_H */
