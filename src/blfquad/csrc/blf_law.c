/*
 * blf_law.c - blfquad.controllers.robust.robust_step in C99, single precision (blf_law.h).
 *
 * Each function below is the compiled law's function of the same name (controllers/robust.py,
 * controllers/attitude.py, rotations.py); docs/robust_law.md derives the terms.  Only the
 * static laws are here: the funnel and adaptive blocks are refused by blf_check_params.
 */
#include <math.h>

#ifdef BLF_DOUBLE
/* The same source in double precision: the build tests/test_c_law.py compares with the
 * compiled float64 law to 1e-12, which separates a porting error from float32's rounding. */
#define float double
#define sqrtf sqrt
#define sinf sin
#define cosf cos
#define tanf tan
#define asinf asin
#define acosf acos
#define atan2f atan2
#define expf exp
#define fabsf fabs
#define fminf fmin
#define fmaxf fmax
#endif

#include "blf_law.h"

#define PI_F ((float)3.14159265358979323846)

/* ---- rotations (rotations.py) ------------------------------------------------------------ */
static void quat_to_rot(const float q[4], float R[3][3])
{
    float n = 1.0f / sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    float qw = q[0] * n, qx = q[1] * n, qy = q[2] * n, qz = q[3] * n;
    R[0][0] = 1.0f - 2.0f * (qy * qy + qz * qz);
    R[0][1] = 2.0f * (qx * qy - qw * qz);
    R[0][2] = 2.0f * (qx * qz + qw * qy);
    R[1][0] = 2.0f * (qx * qy + qw * qz);
    R[1][1] = 1.0f - 2.0f * (qx * qx + qz * qz);
    R[1][2] = 2.0f * (qy * qz - qw * qx);
    R[2][0] = 2.0f * (qx * qz - qw * qy);
    R[2][1] = 2.0f * (qy * qz + qw * qx);
    R[2][2] = 1.0f - 2.0f * (qx * qx + qy * qy);
}

static void rot_to_euler(float R[3][3], float out[3])
{
    float s = fminf(1.0f, fmaxf(-1.0f, -R[2][0]));
    out[0] = atan2f(R[2][1], R[2][2]);
    out[1] = asinf(s);
    out[2] = atan2f(R[1][0], R[0][0]);
}

static void euler_to_rot(float phi, float theta, float psi, float R[3][3])
{
    float cf = cosf(phi), sf = sinf(phi), ct = cosf(theta), st = sinf(theta);
    float cp = cosf(psi), sp = sinf(psi);
    R[0][0] = cp * ct;
    R[0][1] = cp * st * sf - sp * cf;
    R[0][2] = cp * st * cf + sp * sf;
    R[1][0] = sp * ct;
    R[1][1] = sp * st * sf + cp * cf;
    R[1][2] = sp * st * cf - cp * sf;
    R[2][0] = -st;
    R[2][1] = sf * ct;
    R[2][2] = ct * cf;
}

/* ---- attitude helpers (controllers/attitude.py) ------------------------------------------ */
static void desired_attitude(float fx, float fy, float fz, float psi_d, float Rd[3][3])
{
    float n = sqrtf(fx * fx + fy * fy + fz * fz);
    float zx, zy, zz;
    if (n < 1e-9f) {
        zx = 0.0f; zy = 0.0f; zz = 1.0f;
    } else {
        zx = fx / n; zy = fy / n; zz = fz / n;
    }
    float ax = -sinf(psi_d), ay = cosf(psi_d);
    float xx = ay * zz, xy = -ax * zz, xz = ax * zy - ay * zx;
    float xn = sqrtf(xx * xx + xy * xy + xz * xz);
    xx /= xn; xy /= xn; xz /= xn;
    float yx = zy * xz - zz * xy, yy = zz * xx - zx * xz, yz = zx * xy - zy * xx;
    Rd[0][0] = xx; Rd[1][0] = xy; Rd[2][0] = xz;
    Rd[0][1] = yx; Rd[1][1] = yy; Rd[2][1] = yz;
    Rd[0][2] = zx; Rd[1][2] = zy; Rd[2][2] = zz;
}

static void attitude_error_scaled(float Rd[3][3], float R[3][3], float c, float out[3])
{
    for (int n = 0; n < 3; n++) {
        int i = (n + 2) % 3, j = (n + 1) % 3;
        float p = Rd[0][i] * R[0][j] + Rd[1][i] * R[1][j] + Rd[2][i] * R[2][j];
        float m = Rd[0][j] * R[0][i] + Rd[1][j] * R[1][i] + Rd[2][j] * R[2][i];
        out[n] = c * (p - m);
    }
}

static void attitude_error_rate_scaled(float Rd[3][3], float R[3][3], const float e_om[3],
                                       float c, float out[3])
{
    float P[3][3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            P[a][b] = R[0][a] * Rd[0][b] + R[1][a] * Rd[1][b] + R[2][a] * Rd[2][b];
    float tr = P[0][0] + P[1][1] + P[2][2];
    for (int a = 0; a < 3; a++) {
        float s = 0.0f;
        for (int b = 0; b < 3; b++)
            s += ((a == b ? tr : 0.0f) - P[a][b]) * e_om[b];
        out[a] = c * s;
    }
}

static void euler_rate_matrix(float phi, float theta, float W[3][3])
{
    float sf = sinf(phi), cf = cosf(phi), st = sinf(theta), ct = cosf(theta);
    W[0][0] = 1.0f; W[0][1] = 0.0f; W[0][2] = -st;
    W[1][0] = 0.0f; W[1][1] = cf;   W[1][2] = sf * ct;
    W[2][0] = 0.0f; W[2][1] = -sf;  W[2][2] = cf * ct;
}

static void euler_rates(float phi, float theta, const float w[3], float out[3])
{
    float sf = sinf(phi), cf = cosf(phi), tt = tanf(theta), ct = cosf(theta);
    out[0] = w[0] + sf * tt * w[1] + cf * tt * w[2];
    out[1] = cf * w[1] - sf * w[2];
    out[2] = (sf * w[1] + cf * w[2]) / ct;
}

static void inv3(float A[3][3], float out[3][3])
{
    float det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]);
    for (int j = 1; j < 3; j++)
        det += A[0][j] * (A[1][(j + 1) % 3] * A[2][(j + 2) % 3]
                          - A[1][(j + 2) % 3] * A[2][(j + 1) % 3]);
    float d = 1.0f / det;
    for (int i = 0; i < 3; i++) {
        int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
        for (int j = 0; j < 3; j++) {
            int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
            out[j][i] = (A[i1][j1] * A[i2][j2] - A[i1][j2] * A[i2][j1]) * d;
        }
    }
}

/* Smallest (want 0) or largest (want 1) eigenvalue of a symmetric 3 x 3 matrix (Smith 1961). */
static float sym3_eig(float A[3][3], int want)
{
    float sc = 0.0f;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            sc = fmaxf(sc, fabsf(A[a][b]));
    if (sc == 0.0f)
        return 0.0f;
    float a00 = A[0][0] / sc, a11 = A[1][1] / sc, a22 = A[2][2] / sc;
    float a01 = A[0][1] / sc, a02 = A[0][2] / sc, a12 = A[1][2] / sc;
    float p1 = a01 * a01 + a02 * a02 + a12 * a12;
    if (p1 <= 1e-30f) {
        if (want == 0)
            return fminf(a00, fminf(a11, a22)) * sc;
        return fmaxf(a00, fmaxf(a11, a22)) * sc;
    }
    float q = (a00 + a11 + a22) / 3.0f;
    float b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
    float p = sqrtf((b00 * b00 + b11 * b11 + b22 * b22 + 2.0f * p1) / 6.0f);
    float det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
                 + a02 * (a01 * a12 - b11 * a02));
    float r = fminf(1.0f, fmaxf(-1.0f, det / (2.0f * p * p * p)));
    float ang = acosf(r) / 3.0f;
    if (want == 0)
        return (q + 2.0f * p * cosf(ang + 2.0f * PI_F / 3.0f)) * sc;
    return (q + 2.0f * p * cosf(ang)) * sc;
}

static float matrix_norm2(float M[3][3])
{
    float G[3][3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            G[a][b] = M[0][a] * M[0][b] + M[1][a] * M[1][b] + M[2][a] * M[2][b];
    return sqrtf(fmaxf(sym3_eig(G, 1), 0.0f));
}

static void christoffel(float dJ[3][3][3], const float qd[3], float C[3][3])
{
    for (int k = 0; k < 3; k++)
        for (int j = 0; j < 3; j++) {
            float s = 0.0f;
            for (int i = 0; i < 3; i++)
                s += 0.5f * (dJ[i][k][j] + dJ[j][k][i] - dJ[k][i][j]) * qd[i];
            C[k][j] = s;
        }
}

static void attitude_el_model_sc(float sf, float cf, float st, float ct, const float qd[3],
                                 const float inertia[3], float J[3][3], float C[3][3])
{
    float W[3][3] = {{1.0f, 0.0f, -st}, {0.0f, cf, sf * ct}, {0.0f, -sf, cf * ct}};
    float dW[3][3][3] = {{{0.0f}}};
    dW[0][1][1] = -sf; dW[0][1][2] = cf * ct;
    dW[0][2][1] = -cf; dW[0][2][2] = -sf * ct;
    dW[1][0][2] = -ct;
    dW[1][1][2] = -sf * st;
    dW[1][2][2] = -cf * st;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            float s = 0.0f;
            for (int k = 0; k < 3; k++)
                s += W[k][a] * inertia[k] * W[k][b];
            J[a][b] = s;
        }
    float dJ[3][3][3] = {{{0.0f}}};
    for (int i = 0; i < 2; i++)
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) {
                float s = 0.0f;
                for (int k = 0; k < 3; k++)
                    s += inertia[k] * (dW[i][k][a] * W[k][b] + W[k][a] * dW[i][k][b]);
                dJ[i][a][b] = s;
            }
    christoffel(dJ, qd, C);
}

static void unit_coriolis_sc(float sf, float cf, float st, float ct, const float qd[3], int k,
                             float C[3][3])
{
    float W[3], d0[3] = {0.0f, 0.0f, 0.0f}, d1[3] = {0.0f, 0.0f, 0.0f};
    if (k == 0) {
        W[0] = 1.0f; W[1] = 0.0f; W[2] = -st;
        d1[2] = -ct;
    } else if (k == 1) {
        W[0] = 0.0f; W[1] = cf; W[2] = sf * ct;
        d0[1] = -sf; d0[2] = cf * ct;
        d1[2] = -sf * st;
    } else {
        W[0] = 0.0f; W[1] = -sf; W[2] = cf * ct;
        d0[1] = -cf; d0[2] = -sf * ct;
        d1[2] = -cf * st;
    }
    float dJ[3][3][3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            dJ[0][a][b] = d0[a] * W[b] + W[a] * d0[b];
            dJ[1][a][b] = d1[a] * W[b] + W[a] * d1[b];
            dJ[2][a][b] = 0.0f;
        }
    christoffel(dJ, qd, C);
}

/* ---- the robust law's terms (controllers/robust.py) -------------------------------------- */
static float sat_scale(float z0, float z1, float z2, float eps)
{
    float n = sqrtf(z0 * z0 + z1 * z1 + z2 * z2);
    return n >= eps ? 1.0f / n : 1.0f / eps;
}

static float axis_scale(float z, float eps)
{
    float a = fabsf(z);
    return a >= eps ? 1.0f / a : 1.0f / eps;
}

static float barrier_gain(int mode, float z, float z2, float k, float kdot, float lam1)
{
    if (mode < BLF_MODE_RSB)
        return 0.0f;
    float b = 1.0f / (k * k - z * z);
    if (mode == BLF_MODE_FULL_STATE) {
        float k2 = kdot + lam1 * k;
        b *= k2 * k2 - z2 * z2;
    }
    return b;
}

static void command_filter_transition(float wf, float zeta, float dt, float Phi[2][2])
{
    float a = zeta * wf;
    float x = (a * a - wf * wf) * dt * dt;
    float ad = a * dt, ec, es;
    if (fabsf(x) < 1e-3f) {
        float x2 = x * x;
        ec = expf(-ad) * (1.0f + x / 2.0f + x2 / 24.0f + x2 * x / 720.0f + x2 * x2 / 40320.0f);
        es = expf(-ad) * dt * (1.0f + x / 6.0f + x2 / 120.0f + x2 * x / 5040.0f
                               + x2 * x2 / 362880.0f);
    } else if (x < 0.0f) {
        float b = sqrtf(-x);
        ec = expf(-ad) * cosf(b);
        es = expf(-ad) * sinf(b) / b * dt;
    } else {
        float b = sqrtf(x);
        float ep = expf(b - ad), em = expf(-b - ad);
        ec = 0.5f * (ep + em);
        es = 0.5f * (ep - em) / b * dt;
    }
    Phi[0][0] = ec + a * es;
    Phi[0][1] = es;
    Phi[1][0] = -wf * wf * es;
    Phi[1][1] = ec - a * es;
}

static float rho_p_bound(int lumped, float E_p, float mbar, float g, float d_p, float nu_norm)
{
    if (lumped)
        return (E_p * nu_norm + d_p) / (1.0f - E_p);
    return (E_p * nu_norm + E_p * g + (1.0f + E_p) * d_p / mbar) / (1.0f - E_p);
}

static void rho_q_factors_sc(float E_q, float Jbar_q[3][3], float sf, float cf, float st,
                             float ct, const float qdot[3], const float inertia[3], float out[2])
{
    out[0] = (1.0f + E_q) / sym3_eig(Jbar_q, 0);
    float dC = 0.0f;
    if (E_q > 0.0f) {
        float Ck[3][3];
        for (int k = 0; k < 3; k++) {
            unit_coriolis_sc(sf, cf, st, ct, qdot, k, Ck);
            dC += E_q * inertia[k] / (1.0f - E_q) * matrix_norm2(Ck);
        }
    }
    out[1] = dC;
}

static float rho_q_bound(int lumped, float E_q, float d_q, float nu_norm, float qdot_norm,
                         float inv_J_bound, float delta_C_bound)
{
    if (lumped)
        return (E_q * nu_norm + d_q) / (1.0f - E_q);
    return (E_q * nu_norm + inv_J_bound * (delta_C_bound * qdot_norm + d_q)) / (1.0f - E_q);
}

/* ---- the public functions ---------------------------------------------------------------- */
static int positive(float x) { return isfinite(x) && x > 0.0f; }

int blf_check_params(const blf_params_t *p)
{
    if (!(p->mode == 0.0f || p->mode == 1.0f || p->mode == 2.0f))
        return BLF_BAD_MODE;
    if (p->funnel != 0.0f)
        return BLF_NO_FUNNEL;
    if (p->adapt != 0.0f)
        return BLF_NO_ADAPTATION;
    for (int i = 0; i < 3; i++)
        if (!positive(p->k_p[i]) || !positive(p->k_q[i]) || !positive(p->inertia[i]))
            return BLF_BAD_VALUE;
    if (!positive(p->mass) || !positive(p->filter_w) || !positive(p->filter_zeta))
        return BLF_BAD_VALUE;
    return BLF_OK;
}

void blf_reset(blf_memory_t *m)
{
    float *f = (float *)m;
    for (unsigned i = 0; i < sizeof(*m) / sizeof(float); i++)
        f[i] = 0.0f;
}

void blf_step(const blf_params_t *p, blf_memory_t *m, float dt, const blf_measurement_t *y,
              const blf_reference_t *r, blf_command_t *u, blf_error_t *e)
{
    const int mode = (int)p->mode;
    float R[3][3], Rd[3][3], eul[3], qdot[3];
    quat_to_rot(y->quat, R);
    rot_to_euler(R, eul);
    const float *w = y->omega;
    euler_rates(eul[0], eul[1], w, qdot);
    const float mbar = p->mass, g = p->gravity;

    /* ---- outer loop (the static law: σ = 1, κ̄ = κ̄̇ = 0) ---- */
    float zp[3], zpd[3], z2p[3], nup[3];
    for (int i = 0; i < 3; i++) {
        zp[i] = y->pos[i] - r->pos[i];
        zpd[i] = y->vel[i] - r->vel[i];
        float lam = p->lambda1_p[i];
        z2p[i] = zpd[i] + lam * zp[i];
        float b = barrier_gain(mode, zp[i], z2p[i], p->k_p[i], p->k_pd[i], lam);
        nup[i] = (-lam * zpd[i] + r->acc[i]) - b * zp[i] - p->lambda2_p[i] * z2p[i];
    }
    const int lumped = p->rho_form == 1.0f;
    float rho_p = 0.0f;
    if (p->robust != 0.0f) {
        float nn = sqrtf(nup[0] * nup[0] + nup[1] * nup[1] + nup[2] * nup[2]);
        rho_p = rho_p_bound(lumped, p->E_p, mbar, g, p->dist_p, nn);
    }
    const int per_axis = p->sat_form == 1.0f;
    float s = rho_p * sat_scale(z2p[0], z2p[1], z2p[2], p->eps_p);
    float f[3];
    for (int i = 0; i < 3; i++) {
        float si = per_axis ? rho_p * axis_scale(z2p[i], p->eps_p) : s;
        float v = nup[i] - si * z2p[i];
        if (i == 2)
            v += g;
        f[i] = mbar * v;
    }
    desired_attitude(f[0], f[1], f[2], r->yaw, Rd);
    u->thrust = f[0] * R[0][2] + f[1] * R[1][2] + f[2] * R[2][2];

    /* ---- desired attitude rates: command filter on (φ_d, θ_d), analytic yaw ---- */
    float eul_d[3], qd_dot[3], qd_ddot[3];
    rot_to_euler(Rd, eul_d);
    const float wf = p->filter_w, zf = p->filter_zeta;
    if (m->init == 0.0f) {  /* start at rest on the first command */
        m->init = 1.0f;
        m->filter[0] = eul_d[0]; m->filter[1] = 0.0f;
        m->filter[2] = eul_d[1]; m->filter[3] = 0.0f;
        m->filter_in[0] = eul_d[0]; m->filter_in[1] = eul_d[1];
        m->t = 0.0f;
        dt = 0.0f;
    }
    m->t += dt;
    if (dt > 0.0f) {  /* advance over the last interval, driven by the input held since (ZOH) */
        if (dt != m->filter_dt) {  /* a new interval: its Φ, kept (at a fixed rate: once) */
            float Phi[2][2];
            command_filter_transition(wf, zf, dt, Phi);
            m->filter_dt = dt;
            m->filter_phi[0] = Phi[0][0]; m->filter_phi[1] = Phi[0][1];
            m->filter_phi[2] = Phi[1][0]; m->filter_phi[3] = Phi[1][1];
        }
        const float *P = m->filter_phi;
        for (int j = 0; j < 2; j++) {
            float e1 = m->filter[2 * j] - m->filter_in[j], x2 = m->filter[2 * j + 1];
            m->filter[2 * j] = m->filter_in[j] + P[0] * e1 + P[1] * x2;
            m->filter[2 * j + 1] = P[2] * e1 + P[3] * x2;
        }
    }
    for (int j = 0; j < 2; j++) {
        float x1 = m->filter[2 * j], x2 = m->filter[2 * j + 1];
        m->filter_in[j] = eul_d[j];
        qd_dot[j] = x2;
        qd_ddot[j] = wf * wf * (eul_d[j] - x1) - 2.0f * zf * wf * x2;
    }
    qd_dot[2] = r->yaw_rate;
    qd_ddot[2] = r->yaw_acc;
    const int consistent = p->inner == 1.0f;
    if (consistent) {
        eul_d[0] = m->filter[0];
        eul_d[1] = m->filter[2];
        euler_to_rot(eul_d[0], eul_d[1], r->yaw, Rd);
    }

    /* ---- inner loop ---- */
    float zq[3], zq_dot[3], z2q[3], nuq[3], Wd[3][3], e_om[3];
    const float c_err = p->half;
    attitude_error_scaled(Rd, R, c_err, zq);
    euler_rate_matrix(eul_d[0], eul_d[1], Wd);
    float wd0 = Wd[0][0] * qd_dot[0] + Wd[0][1] * qd_dot[1] + Wd[0][2] * qd_dot[2];
    float wd1 = Wd[1][0] * qd_dot[0] + Wd[1][1] * qd_dot[1] + Wd[1][2] * qd_dot[2];
    float wd2 = Wd[2][0] * qd_dot[0] + Wd[2][1] * qd_dot[1] + Wd[2][2] * qd_dot[2];
    for (int a = 0; a < 3; a++) {
        float s_a = 0.0f;
        for (int k = 0; k < 3; k++)
            s_a += R[k][a] * (Rd[k][0] * wd0 + Rd[k][1] * wd1 + Rd[k][2] * wd2);
        e_om[a] = w[a] - s_a;
    }
    attitude_error_rate_scaled(Rd, R, e_om, c_err, zq_dot);
    for (int i = 0; i < 3; i++) {
        float lam = p->lambda1_q[i];
        z2q[i] = consistent ? zq_dot[i] + lam * zq[i] : qdot[i] - (-lam * zq[i] + qd_dot[i]);
        float b = barrier_gain(mode, zq[i], z2q[i], p->k_q[i], p->k_qd[i], lam);
        nuq[i] = (-lam * zq_dot[i] + qd_ddot[i]) - b * zq[i] - p->lambda2_q[i] * z2q[i];
    }
    float J[3][3], C[3][3];
    float sf = sinf(eul[0]), cf = cosf(eul[0]), st = sinf(eul[1]), ct = cosf(eul[1]);
    attitude_el_model_sc(sf, cf, st, ct, qdot, p->inertia, J, C);
    float rho_q = 0.0f;
    if (p->robust != 0.0f) {
        float nq = sqrtf(nuq[0] * nuq[0] + nuq[1] * nuq[1] + nuq[2] * nuq[2]);
        float fac[2] = {0.0f, 0.0f};
        if (!lumped)
            rho_q_factors_sc(p->E_q, J, sf, cf, st, ct, qdot, p->inertia, fac);
        float qn = sqrtf(qdot[0] * qdot[0] + qdot[1] * qdot[1] + qdot[2] * qdot[2]);
        rho_q = rho_q_bound(lumped, p->E_q, p->dist_q, nq, qn, fac[0], fac[1]);
    }
    s = rho_q * sat_scale(z2q[0], z2q[1], z2q[2], p->eps_q);
    float nu[3], tq[3], W[3][3], Winv[3][3];
    for (int i = 0; i < 3; i++) {
        float si = per_axis ? rho_q * axis_scale(z2q[i], p->eps_q) : s;
        nu[i] = nuq[i] - si * z2q[i];
    }
    for (int a = 0; a < 3; a++)
        tq[a] = (J[a][0] * nu[0] + J[a][1] * nu[1] + J[a][2] * nu[2]
                 + C[a][0] * qdot[0] + C[a][1] * qdot[1] + C[a][2] * qdot[2]);
    /* τ_body = W⁻ᵀ τ_q */
    euler_rate_matrix(eul[0], eul[1], W);
    inv3(W, Winv);
    for (int a = 0; a < 3; a++)
        u->moment[a] = Winv[0][a] * tq[0] + Winv[1][a] * tq[1] + Winv[2][a] * tq[2];
    for (int i = 0; i < 3; i++) {
        e->pos[i] = zp[i];
        e->att[i] = zq[i];
        e->z2_pos[i] = z2p[i];
        e->z2_att[i] = z2q[i];
    }
}
