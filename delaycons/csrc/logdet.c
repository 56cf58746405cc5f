/* det M(p) of a small delay system at many points, compiled.

   M(p) = diag(p - d) - C(p), C_rc(p) = a_e exp(-tau_e p) for each coupling entry e at its own
   place (r_e, c_e) off the diagonal (DelaySystem.places_distinct). For every point this does
   what analysis.spectrum.contour.log_det does with numpy for such a system:
     - the row lengths l_i = sqrt(|p - d_i|^2 + sum_e |a_e|^2 exp(-2 tau_e Re p)) over row i's
       entries, and M(p) with its rows divided by them;
     - an LU with partial pivoting (the pivot of largest |re| + |im|, as LAPACK's getrf picks it);
     - the phase of det, log |det| + sum_i log l_i, and the smallest over the largest |pivot|.
   A numpy call costs a microsecond whatever its size, and a contour count evaluates M(p) at
   hundreds of thousands of points in batches of a few thousand; here a point of a 5-state
   system costs about that microsecond in all. */
#include <math.h>
#include <float.h>
#include <stdint.h>
#include <stdlib.h>

/* Returns -1, or the index of the first point whose row lengths overflow (or are NaN): the
   caller names it (-2: out of memory). p is (k,) complex as (re, im) pairs; phase (k,) complex
   likewise; scaled (k,) is log |det| of the scaled matrix, logabs (k,) log |det M(p)|. */
int64_t dc_log_det(int64_t n, int64_t e, const double *diagonal, const int64_t *rows, const int64_t *cols,
                   const double *values, const double *delays, int64_t k, const double *p,
                   double *phase, double *scaled, double *logabs, double *pivot_ratio)
{
    double *re = malloc(sizeof(double) * (size_t)(2 * n * n + n + e));
    if (re == NULL)
        return -2;
    double *im = re + n * n, *len = im + n * n, *decay = len + n;
    double decay_at = NAN;                 /* the Re p that decay[] holds |e^{-tau p}| for */
    for (int64_t t = 0; t < k; ++t) {
        const double pr = p[2 * t], pi = p[2 * t + 1];
        if (!(pr == decay_at)) {            /* the points of a vertical side share Re p */
            for (int64_t j = 0; j < e; ++j)
                decay[j] = exp(-delays[j] * pr);
            decay_at = pr;
        }
        for (int64_t i = 0; i < n; ++i) {
            const double dr = pr - diagonal[i];
            len[i] = dr * dr + pi * pi;
        }
        for (int64_t j = 0; j < e; ++j) {
            const double size = values[j] * decay[j];
            len[rows[j]] += size * size;
        }
        double log_lengths = 0.0;
        for (int64_t i = 0; i < n; ++i) {
            len[i] = sqrt(len[i]);
            if (!isfinite(len[i])) {
                free(re);
                return t;
            }
            if (len[i] < DBL_MIN)
                len[i] = DBL_MIN;
            log_lengths += log(len[i]);
        }
        for (int64_t q = 0; q < n * n; ++q)
            re[q] = im[q] = 0.0;
        for (int64_t i = 0; i < n; ++i) {
            re[i * n + i] = (pr - diagonal[i]) / len[i];
            im[i * n + i] = pi / len[i];
        }
        for (int64_t j = 0; j < e; ++j) {
            /* -a e^{-tau p} = -a e^{-tau pr} (cos(tau pi) - i sin(tau pi)) */
            const double mag = -values[j] * decay[j] / len[rows[j]];
            const double arg = delays[j] * pi;
            re[rows[j] * n + cols[j]] = mag * cos(arg);
            im[rows[j] * n + cols[j]] = -mag * sin(arg);
        }
        /* LU with partial pivoting, in place */
        double ph_re = 1.0, ph_im = 0.0, log_det = 0.0, u_min = INFINITY, u_max = 0.0;
        int swaps = 0, singular = 0;
        for (int64_t c = 0; c < n; ++c) {
            int64_t piv = c;
            double best = fabs(re[c * n + c]) + fabs(im[c * n + c]);
            for (int64_t r = c + 1; r < n; ++r) {
                const double size = fabs(re[r * n + c]) + fabs(im[r * n + c]);
                if (size > best) {
                    best = size;
                    piv = r;
                }
            }
            if (piv != c) {
                swaps ^= 1;
                for (int64_t q = 0; q < n; ++q) {
                    double tr = re[c * n + q], ti = im[c * n + q];
                    re[c * n + q] = re[piv * n + q];
                    im[c * n + q] = im[piv * n + q];
                    re[piv * n + q] = tr;
                    im[piv * n + q] = ti;
                }
            }
            const double ur = re[c * n + c], ui = im[c * n + c];
            const double u = hypot(ur, ui);
            u_min = u < u_min ? u : u_min;
            u_max = u > u_max ? u : u_max;
            if (!(u > 0.0)) {               /* an exactly zero (or NaN) pivot: det = 0 */
                singular = 1;
                break;
            }
            log_det += log(u);
            const double cr = ur / u, ci = ui / u;
            const double nr = ph_re * cr - ph_im * ci;
            ph_im = ph_re * ci + ph_im * cr;
            ph_re = nr;
            /* 1 / pivot = conj(u) / |u|^2 */
            const double inv_r = ur / (u * u), inv_i = -ui / (u * u);
            for (int64_t r = c + 1; r < n; ++r) {
                const double lr = re[r * n + c] * inv_r - im[r * n + c] * inv_i;
                const double li = re[r * n + c] * inv_i + im[r * n + c] * inv_r;
                if (lr == 0.0 && li == 0.0)
                    continue;
                for (int64_t q = c + 1; q < n; ++q) {
                    const double ar = re[c * n + q], ai = im[c * n + q];
                    re[r * n + q] -= lr * ar - li * ai;
                    im[r * n + q] -= lr * ai + li * ar;
                }
            }
        }
        if (singular) {
            phase[2 * t] = 0.0;
            phase[2 * t + 1] = 0.0;
            scaled[t] = logabs[t] = -INFINITY;
            pivot_ratio[t] = 0.0;
            continue;
        }
        phase[2 * t] = swaps ? -ph_re : ph_re;
        phase[2 * t + 1] = swaps ? -ph_im : ph_im;
        scaled[t] = log_det;
        logabs[t] = log_det + log_lengths;
        pivot_ratio[t] = u_min / u_max;
    }
    free(re);
    return -1;
}
