/* The two inner loops of one shift-invert solve on a large block, compiled.

   The shift-invert eigensolvers of analysis.spectrum apply (A_N - sigma I)^{-1} of a large
   block's collocated generator hundreds of times per shift. Each application reads the delayed
   terms off the nodal values (dc_coupling) and solves the Jacobi-scaled collocated
   characteristic matrix (I - K) x = b (dc_bicgstab). On the 9,926-state block of the
   10,000-agent benchmark with 27 nodes, the reading takes 1.8 ms here against 6.5 ms for scipy's
   sparse product of the same numbers (whose loop over two right-hand sides, the real and the
   imaginary parts, does not vectorise), and a solve 5.7 ms against 6.7 ms for scipy's bicgstab
   (the two sparse products per iteration are most of both).

   BiCGSTAB is van der Vorst's (SIAM J. Sci. Stat. Comput. 13 (1992) 631-644), unpreconditioned,
   from x = 0, with the shadow residual r^ = b, stopped on the recursive residual as scipy's is.
   Complex numbers are (re, im) pairs of doubles, the layout of numpy's complex128; no C99
   complex type, so that the extension builds with any C compiler. */
#include <math.h>
#include <stdint.h>

typedef struct {
    double re, im;
} cplx;

static inline cplx c_mul(cplx a, cplx b)
{
    cplx out = {a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re};
    return out;
}

static inline cplx c_div(cplx a, cplx b)
{
    /* Smith's algorithm: no overflow from squaring b's parts */
    cplx out;
    if (fabs(b.re) >= fabs(b.im)) {
        double r = b.im / b.re, d = b.re + b.im * r;
        out.re = (a.re + a.im * r) / d;
        out.im = (a.im - a.re * r) / d;
    } else {
        double r = b.re / b.im, d = b.re * r + b.im;
        out.re = (a.re * r + a.im) / d;
        out.im = (a.im * r - a.re) / d;
    }
    return out;
}

/* conj(x) . y */
static cplx c_dot(int64_t n, const cplx *x, const cplx *y)
{
    double re = 0.0, im = 0.0;
    for (int64_t i = 0; i < n; ++i) {
        re += x[i].re * y[i].re + x[i].im * y[i].im;
        im += x[i].re * y[i].im - x[i].im * y[i].re;
    }
    cplx out = {re, im};
    return out;
}

/* y = A x */
static void csr_product(int64_t n, const int64_t *indptr, const int64_t *indices, const cplx *data,
                        const cplx *x, cplx *y)
{
    for (int64_t i = 0; i < n; ++i) {
        double re = 0.0, im = 0.0;
        for (int64_t k = indptr[i]; k < indptr[i + 1]; ++k) {
            const cplx a = data[k], v = x[indices[k]];
            re += a.re * v.re - a.im * v.im;
            im += a.re * v.im + a.im * v.re;
        }
        y[i].re = re;
        y[i].im = im;
    }
}

static int is_zero(cplx z)
{
    return z.re == 0.0 && z.im == 0.0;
}

/* Solves A x = b to ||b - A x|| <= rtol ||b|| (the recursive residual) in at most maxiter
   iterations. work holds 5 n complex numbers. Returns the iterations taken, -1 when maxiter
   ran out, -2 on a breakdown (a zero inner product, or a non-finite residual). x is written in
   every case: the caller checks the true residual. */
int64_t dc_bicgstab(int64_t n, const int64_t *indptr, const int64_t *indices, const double *data_d,
                    const double *b_d, double *x_d, double rtol, int64_t maxiter, double *work_d)
{
    const cplx *data = (const cplx *)data_d, *b = (const cplx *)b_d;
    cplx *x = (cplx *)x_d, *work = (cplx *)work_d;
    cplx *r = work, *p = work + n, *v = work + 2 * n, *s = work + 3 * n, *t = work + 4 * n;
    const cplx *rhat = b;
    double bnorm = 0.0;
    for (int64_t i = 0; i < n; ++i) {
        x[i].re = x[i].im = 0.0;
        r[i] = b[i];
        p[i].re = p[i].im = v[i].re = v[i].im = 0.0;
        bnorm += b[i].re * b[i].re + b[i].im * b[i].im;
    }
    bnorm = sqrt(bnorm);
    if (bnorm == 0.0)
        return 0;
    const double stop = rtol * bnorm;
    cplx rho_prev = {1.0, 0.0}, alpha = {1.0, 0.0}, omega = {1.0, 0.0};
    cplx rho = c_dot(n, rhat, r);
    for (int64_t it = 1; it <= maxiter; ++it) {
        if (is_zero(rho))
            return -2;
        const cplx beta = c_mul(c_div(rho, rho_prev), c_div(alpha, omega));
        for (int64_t i = 0; i < n; ++i) {          /* p = r + beta (p - omega v) */
            const cplx q = {p[i].re - (omega.re * v[i].re - omega.im * v[i].im),
                            p[i].im - (omega.re * v[i].im + omega.im * v[i].re)};
            p[i].re = r[i].re + beta.re * q.re - beta.im * q.im;
            p[i].im = r[i].im + beta.re * q.im + beta.im * q.re;
        }
        csr_product(n, indptr, indices, data, p, v);
        const cplx rv = c_dot(n, rhat, v);
        if (is_zero(rv))
            return -2;
        alpha = c_div(rho, rv);
        double snorm = 0.0;
        for (int64_t i = 0; i < n; ++i) {          /* s = r - alpha v */
            s[i].re = r[i].re - (alpha.re * v[i].re - alpha.im * v[i].im);
            s[i].im = r[i].im - (alpha.re * v[i].im + alpha.im * v[i].re);
            snorm += s[i].re * s[i].re + s[i].im * s[i].im;
        }
        if (!isfinite(snorm))
            return -2;
        if (sqrt(snorm) <= stop) {
            for (int64_t i = 0; i < n; ++i) {
                x[i].re += alpha.re * p[i].re - alpha.im * p[i].im;
                x[i].im += alpha.re * p[i].im + alpha.im * p[i].re;
            }
            return it;
        }
        csr_product(n, indptr, indices, data, s, t);
        double tt = 0.0, ts_re = 0.0, ts_im = 0.0;
        for (int64_t i = 0; i < n; ++i) {
            tt += t[i].re * t[i].re + t[i].im * t[i].im;
            ts_re += t[i].re * s[i].re + t[i].im * s[i].im;
            ts_im += t[i].re * s[i].im - t[i].im * s[i].re;
        }
        if (tt == 0.0)
            return -2;
        omega.re = ts_re / tt;
        omega.im = ts_im / tt;
        double rnorm = 0.0, rho_re = 0.0, rho_im = 0.0;
        for (int64_t i = 0; i < n; ++i) {          /* x += alpha p + omega s, r = s - omega t */
            x[i].re += alpha.re * p[i].re - alpha.im * p[i].im + omega.re * s[i].re - omega.im * s[i].im;
            x[i].im += alpha.re * p[i].im + alpha.im * p[i].re + omega.re * s[i].im + omega.im * s[i].re;
            r[i].re = s[i].re - (omega.re * t[i].re - omega.im * t[i].im);
            r[i].im = s[i].im - (omega.re * t[i].im + omega.im * t[i].re);
            rnorm += r[i].re * r[i].re + r[i].im * r[i].im;
            rho_re += rhat[i].re * r[i].re + rhat[i].im * r[i].im;
            rho_im += rhat[i].re * r[i].im - rhat[i].im * r[i].re;
        }
        if (!isfinite(rnorm))
            return -2;
        if (sqrt(rnorm) <= stop)
            return it;
        if (is_zero(omega))
            return -2;
        rho_prev = rho;
        rho.re = rho_re;
        rho.im = rho_im;
    }
    return -1;
}

/* rhs_i = sum over row i's coupling entries e of sum_k coef[e, k] h[col_e, k]: the delayed terms'
   reading of the nodal values h (complex, n rows of `nodes` values, ld complex numbers apart),
   coef[e, k] = a_e ell_e(theta_k) (real, (E, nodes)), the entries sorted by row (indptr). */
void dc_coupling(int64_t n, const int64_t *indptr, const int64_t *cols, const double *coef, int64_t nodes,
                 const double *h_d, int64_t ld, double *out_d)
{
    const cplx *h = (const cplx *)h_d;
    cplx *out = (cplx *)out_d;
    for (int64_t i = 0; i < n; ++i) {
        double re = 0.0, im = 0.0;
        for (int64_t e = indptr[i]; e < indptr[i + 1]; ++e) {
            const double *c = coef + e * nodes;
            const cplx *row = h + cols[e] * ld;
            for (int64_t k = 0; k < nodes; ++k) {
                re += c[k] * row[k].re;
                im += c[k] * row[k].im;
            }
        }
        out[i].re = re;
        out[i].im = im;
    }
}
