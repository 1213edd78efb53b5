/*
 * blf_host.c - the host's door into blf_law.c: blfquad's float64 vectors in, float64 out.
 *
 * blfquad flies the C law through these functions (blfquad.controllers.c_law).  Each vector
 * is rounded to float32 into its record (the records are float arrays in the vectors' order,
 * blf_records.h), the single-precision law runs, and its outputs are widened back, so the
 * memory kept between steps is exactly the float32 memory the firmware would keep.  Not part
 * of the firmware app.
 */
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#include <stddef.h>
#include <time.h>

#ifdef BLF_DOUBLE
#define float double /* the double-precision test build (see blf_law.c) */
#endif

#include "blf_convert.h"
#include "blf_law.h"

#define FLOATS(T) (sizeof(T) / sizeof(float))
#define T_SLOT (offsetof(blf_memory_t, t) / sizeof(float)) /* the memory's time, s */

unsigned blf_host_sizes(unsigned which)
{
    switch (which) {
    case 0: return FLOATS(blf_params_t);
    case 1: return FLOATS(blf_memory_t);
    case 2: return FLOATS(blf_measurement_t);
    case 3: return FLOATS(blf_reference_t);
    case 4: return FLOATS(blf_command_t);
    case 5: return FLOATS(blf_error_t);
    default: return 0;
    }
}

int blf_host_check(const double *cp)
{
    blf_params_t p;
    blf_narrow(cp, &p, FLOATS(p));
    return blf_check_params(&p);
}

/* The engine's controller step (t, y, r, cp, mem, u, e) with the error's length n_e. */
void blf_host_step(double t, const double *y, const double *r, const double *cp, double *mem,
                   double *u, double *e, long n_e)
{
    blf_params_t p;
    blf_memory_t m;
    blf_measurement_t ym;
    blf_reference_t rm;
    blf_command_t um;
    blf_error_t em;
    blf_narrow(cp, &p, FLOATS(p));
    blf_narrow(mem, &m, FLOATS(m));
    blf_narrow(y, &ym, FLOATS(ym));
    blf_narrow(r, &rm, FLOATS(rm));
    /* the interval in double, as the compiled law takes it; the memory keeps the time */
    double dt = m.init != 0.0f ? t - mem[T_SLOT] : 0.0;
    blf_step(&p, &m, (float)dt, &ym, &rm, &um, &em);
    blf_widen(&m, mem, FLOATS(m));
    mem[T_SLOT] = t;
    blf_widen(&um, u, FLOATS(um));
    blf_widen(&em, e, n_e < (long)FLOATS(em) ? (unsigned)n_e : FLOATS(em));
}

/* Mean wall time of one blf_step, ns, over n steps of the same inputs dt apart (so the
 * command filter runs): the law's own cost, without the conversions. */
double blf_host_step_ns(const double *y, const double *r, const double *cp, double dt, long n)
{
    blf_params_t p;
    blf_memory_t m;
    blf_measurement_t ym;
    blf_reference_t rm;
    blf_command_t um;
    blf_error_t em;
    blf_narrow(cp, &p, FLOATS(p));
    blf_narrow(y, &ym, FLOATS(ym));
    blf_narrow(r, &rm, FLOATS(rm));
    blf_reset(&m);
    volatile float sink = 0.0f;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long i = 0; i < n; i++) {
        blf_step(&p, &m, (float)dt, &ym, &rm, &um, &em);
        sink += um.thrust;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    (void)sink;
    return ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec)) / (double)n;
}
