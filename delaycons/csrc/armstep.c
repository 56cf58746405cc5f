/* The paper's sampled step for planar arms without gravity, compiled.

   The same update as the numpy kernel simulation.kernels.SampledArmStep (and so as
   SampledStepper with PaperProtocol and SlotineLi), agent by agent in plain loops: for a few
   agents numpy's cost is its calls, not its arithmetic, and a step here costs less than one
   of them. Python reaches the two functions below through ctypes (simulation/native.py).

   Buffers are row-major (rows, n) blocks of doubles, row r holding one quantity for agents
   0..n-1, as in the numpy kernels:
     x     (10, n)  q1, q2, q̇1, q̇2, v1, v2, â1..â4 (the simulation's state)
     ring  (slots, 6, n)  the transmitted rows q, q̇, v of the last `slots` samples, slot k mod slots
     sums  (6, n)   scratch: the link sums S_q, S_q̇ (weights w) and S_v (weights b)
     tau   (2, n)   the torque held over the coming sample
     next  (6, n)   v and â at t_k + h (forward Euler of eqs. 4 and 11)
   Nothing here asks for fast-math reordering, so a non-finite value propagates as it does in
   numpy; results differ from the numpy kernels by rounding only (a compiler may still fuse a
   multiply and an add where the machine has the instruction). */
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    int64_t n, e, slots, substeps;
    double h;                 /* sample period */
    double hs;                /* RK4 step: h / substeps */
    const double *a;          /* (4, n) minimal parameters a1..a4 */
    const double *K, *Gamma;  /* (n,) gains */
    const double *d_w, *d_b, *d_t;   /* (n,) in-degrees d_w, d_b and D_T = 1 + sum w T */
    const int64_t *to, *frm, *lag;   /* (e,) receiver, sender, delay in samples */
    const double *w, *b;      /* (e,) link weights */
    double *ring, *sums, *tau, *next;
} dc_arm;

/* Record x's transmitted rows at t_k, read the links and form the controls (tau, next). */
void dc_arm_evaluate(const dc_arm *p, int64_t k, const double *x)
{
    const int64_t n = p->n, row = 6 * n, slot = k % p->slots;
    double *sums = p->sums;
    memcpy(p->ring + slot * row, x, (size_t)row * sizeof(double));
    memset(sums, 0, (size_t)row * sizeof(double));
    for (int64_t l = 0; l < p->e; ++l) {
        int64_t at = slot - p->lag[l];
        if (at < 0)
            at += p->slots;
        const double *src = p->ring + at * row + p->frm[l];
        double *dst = sums + p->to[l];
        const double w = p->w[l], b = p->b[l];
        for (int r = 0; r < 4; ++r)
            dst[r * n] += w * src[r * n];
        dst[4 * n] += b * src[4 * n];
        dst[5 * n] += b * src[5 * n];
    }
    for (int64_t i = 0; i < n; ++i) {
        const double q1 = x[i], q2 = x[n + i], qd1 = x[2 * n + i], qd2 = x[3 * n + i];
        const double v1 = x[4 * n + i], v2 = x[5 * n + i];
        const double a1 = x[6 * n + i], a2 = x[7 * n + i], a3 = x[8 * n + i], a4 = x[9 * n + i];
        const double dw = p->d_w[i], db = p->d_b[i], dt = p->d_t[i];
        /* observer (eq. 4), reference velocity and its rate (eq. 6), sliding variable (eq. 7) */
        const double vd1 = sums[4 * n + i] - db * v1, vd2 = sums[5 * n + i] - db * v2;
        const double z1 = dt * v1 - dw * q1 + sums[i], z2 = dt * v2 - dw * q2 + sums[n + i];
        const double zd1 = dt * vd1 - dw * qd1 + sums[2 * n + i];
        const double zd2 = dt * vd2 - dw * qd2 + sums[3 * n + i];
        const double s1 = qd1 - z1, s2 = qd2 - z2;
        /* the regressor of eq. (3) at (q, q̇, ζ, ζ̇) */
        const double c = cos(q2), sn = sin(q2);
        const double u = 2.0 * zd1 + zd2, r = qd2 * z1 + (qd1 + qd2) * z2;
        const double y13 = c * u - sn * r, y14 = sn * u + c * r;
        const double y22 = zd1 + zd2;
        const double y23 = c * zd1 + sn * qd1 * z1, y24 = sn * zd1 - c * qd1 * z1;
        const double K = p->K[i], hg = p->h * p->Gamma[i];
        /* Slotine-Li's law (eq. 10) and the adaptation (eq. 11) */
        p->tau[i] = zd1 * a1 + zd2 * a2 + y13 * a3 + y14 * a4 - K * s1;
        p->tau[n + i] = y22 * a2 + y23 * a3 + y24 * a4 - K * s2;
        p->next[i] = v1 + p->h * vd1;
        p->next[n + i] = v2 + p->h * vd2;
        p->next[2 * n + i] = a1 - hg * (zd1 * s1);
        p->next[3 * n + i] = a2 - hg * (zd2 * s1 + y22 * s2);
        p->next[4 * n + i] = a3 - hg * (y13 * s1 + y23 * s2);
        p->next[5 * n + i] = a4 - hg * (y14 * s1 + y24 * s2);
    }
}

/* q̈ of arm i (eq. 2 without gravity) at (q2, q̇) under the torque (t1, t2). */
static inline void accel(const double *a, int64_t n, int64_t i, double q2, double u1, double u2,
                         double t1, double t2, double *f1, double *f2)
{
    const double c = cos(q2), sn = sin(q2);
    const double A = a[2 * n + i] * c + a[3 * n + i] * sn, E = a[2 * n + i] * sn - a[3 * n + i] * c;
    const double m11 = a[i] + 2.0 * A, m12 = a[n + i] + A, m22 = a[n + i];
    const double r1 = t1 + E * (2.0 * u1 * u2 + u2 * u2), r2 = t2 - E * u1 * u1;
    const double det = m11 * m22 - m12 * m12;
    *f1 = (m22 * r1 - m12 * r2) / det;
    *f2 = (m11 * r2 - m12 * r1) / det;
}

/* Move x from t_k to t_k + h: v and â take `next`, the arms `substeps` classical RK4 steps
   under the held tau. */
void dc_arm_advance(const dc_arm *p, double *x)
{
    const int64_t n = p->n;
    const double hs = p->hs, half = 0.5 * hs, sixth = hs / 6.0;
    memcpy(x + 4 * n, p->next, (size_t)(6 * n) * sizeof(double));
    for (int64_t i = 0; i < n; ++i) {
        double q1 = x[i], q2 = x[n + i], u1 = x[2 * n + i], u2 = x[3 * n + i];
        const double t1 = p->tau[i], t2 = p->tau[n + i];
        for (int64_t sub = 0; sub < p->substeps; ++sub) {
            double a11, a12, a21, a22, a31, a32, a41, a42;
            accel(p->a, n, i, q2, u1, u2, t1, t2, &a11, &a12);
            const double u21 = u1 + half * a11, u22 = u2 + half * a12;
            accel(p->a, n, i, q2 + half * u2, u21, u22, t1, t2, &a21, &a22);
            const double u31 = u1 + half * a21, u32 = u2 + half * a22;
            accel(p->a, n, i, q2 + half * u22, u31, u32, t1, t2, &a31, &a32);
            const double u41 = u1 + hs * a31, u42 = u2 + hs * a32;
            accel(p->a, n, i, q2 + hs * u32, u41, u42, t1, t2, &a41, &a42);
            q1 += sixth * (u1 + 2.0 * u21 + 2.0 * u31 + u41);
            q2 += sixth * (u2 + 2.0 * u22 + 2.0 * u32 + u42);
            u1 += sixth * (a11 + 2.0 * a21 + 2.0 * a31 + a41);
            u2 += sixth * (a12 + 2.0 * a22 + 2.0 * a32 + a42);
        }
        x[i] = q1;
        x[n + i] = q2;
        x[2 * n + i] = u1;
        x[3 * n + i] = u2;
    }
}

/* The size of dc_arm, so that Python can check its ctypes mirror against it. */
int64_t dc_arm_struct_size(void)
{
    return (int64_t)sizeof(dc_arm);
}
