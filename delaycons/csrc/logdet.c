/* det M(p) of a small delay system at many points, compiled.

   M(p) = diag(p - d) - C(p), C_rc(p) = a_e exp(-tau_e p) for each coupling entry e at its own
   place (r_e, c_e) off the diagonal (DelaySystem.places_distinct). For every point this does
   what analysis.spectrum.contour.log_det does with numpy for such a system:
     - the row lengths l_i = sqrt(|p - d_i|^2 + sum_e |a_e|^2 exp(-2 tau_e Re p)) over row i's
       entries, and M(p) with its rows divided by them;
     - an LU with partial pivoting (the pivot of largest |re| + |im|, as LAPACK's getrf picks it);
     - the phase of det, log |det| + sum_i log l_i, and the smallest over the largest |pivot|.
   A numpy call costs a microsecond whatever its size, and a contour count evaluates M(p) at
   hundreds of thousands of points in batches of a few thousand; here a point and its companion
   (below) of a 5-state system of 20 delays cost 0.7 us in all, most of it in the sines and
   cosines of tau_e Im p; where the points are evenly spaced along a side (a side's first
   samples, most of a count's) 0.3 us, as the factors are then turned from point to point.

   dc_log_det_pairs also evaluates each point's companion p + s a tiny step s away (the contour
   code's difference quotient): there e^{-tau p - tau s} = e^{-tau p} e^{-tau s}, and the second
   factor is the same for the points of a side (one step along it) and kept while s repeats; the
   two matrices are then eliminated together (pair), so the companion costs a fraction of a
   point. */
#include <math.h>
#include <float.h>
#include <stdint.h>
#include <stdlib.h>

/* point(), pair() and turns() twice over where the compiler and the loader can pick a function's
   version when the module loads (GCC's and Clang's target_clones, an ELF ifunc): for x86-64
   processors with AVX2, whose 256-bit vectors eliminate two columns at once and take four sines
   and cosines, and for the others. Neither has a fused multiply-add (the compiler's -mavx2 does
   not imply -mfma), so the two round every operation alike: their results are the same bits.
   (-DDELAYCONS_ONE_VERSION builds the one for all.) */
#if defined(__x86_64__) && defined(__ELF__) && defined(__has_attribute) && !defined(DELAYCONS_ONE_VERSION)
#if __has_attribute(target_clones)
#define WIDE_CLONES __attribute__((target_clones("avx2", "default")))
#endif
#endif
#ifndef WIDE_CLONES
#define WIDE_CLONES
#endif

typedef struct {
    int64_t n, e;
    const double *diagonal, *values;
    const int64_t *rows, *cols;
    double *re, *im, *len;          /* (n, n), (n, n) and (n,) work arrays */
} work;

/* x = (re, im) times the factor (fr, fi) != 0, with x kept within [2^-500, 2^500] in the 1-norm by
   powers of 2 taken into the exponent: x lies there already, and a factor outside is brought in
   first, so the product neither under- nor overflows. (Both branches are almost never taken, where
   frexp at every factor cost 5 % of a point.) */
static inline void times(double *re, double *im, int64_t *exponent, double fr, double fi)
{
    int shift;
    const double factor_size = fabs(fr) + fabs(fi);
    if (factor_size > 0x1p+500 || factor_size < 0x1p-500) {
        frexp(factor_size, &shift);
        fr = ldexp(fr, -shift);
        fi = ldexp(fi, -shift);
        *exponent += shift;
    }
    const double nr = *re * fr - *im * fi;
    *im = *re * fi + *im * fr;
    *re = nr;
    const double size = fabs(*re) + fabs(*im);
    if (size > 0x1p+500 || size < 0x1p-500) {
        frexp(size, &shift);
        *re = ldexp(*re, -shift);
        *im = ldexp(*im, -shift);
        *exponent += shift;
    }
}

/* Exchanges a[k] and b[k], k < count: two rows of an LU's work array from the pivot's column on
   (for pair()'s lanes, two doubles a lane: GCC's and Clang's vector types alias their elements). */
static inline void swap_span(double *a, double *b, int64_t count)
{
    for (int64_t k = 0; k < count; ++k) {
        const double x = a[k];
        a[k] = b[k];
        b[k] = x;
    }
}

/* off[i] = sum over row i's entries of (|a_e| e^{-tau_e Re p})^2, mag_e = e^{-tau_e Re p}: the
   delay terms' part of the squared row lengths, the same all along a vertical side. */
static void off_sums(const work *w, const double *mag, double *off)
{
    for (int64_t i = 0; i < w->n; ++i)
        off[i] = 0.0;
    for (int64_t j = 0; j < w->e; ++j) {
        const double size = w->values[j] * mag[j];
        off[w->rows[j]] += size * size;
    }
}

/* One point p = pr + i pi, its links' factors e^{-tau_e p} = (fr_e, fi_e) and off_sums of their
   moduli given: writes the outputs of index t. Returns 0, or 1 when the row lengths overflow (or
   are NaN). The LU swaps rows from the pivot's column on and updates them right of it: the
   entries left of those are never read again (a 10 x 10 LU updated 476 entries where it needs
   these 285: a sixth of a point's time). The pivots' product is kept unnormalised (times), so
   that neither a square root nor a frexp lies on the elimination's path. */
WIDE_CLONES
static int point(const work *w, double pr, double pi, const double *off, const double *fr, const double *fi,
                 int64_t t, double *phase, double *scaled, double *logabs, double *pivot_ratio)
{
    const int64_t n = w->n, e = w->e, s = n;
    double *re = w->re, *im = w->im, *len = w->len;
    double lengths = 1.0, zero = 0.0;          /* the product of the row lengths, times 2^lengths_exponent */
    int64_t lengths_exponent = 0;
    for (int64_t i = 0; i < n; ++i) {
        const double dr = pr - w->diagonal[i];
        const double l2 = dr * dr + pi * pi + off[i];
        const double l = sqrt(l2);
        if (!isfinite(l))
            return 1;
        len[i] = l < DBL_MIN ? DBL_MIN : l;
        times(&lengths, &zero, &lengths_exponent, len[i], 0.0);
    }
    for (int64_t q = 0; q < n * s; ++q)
        re[q] = im[q] = 0.0;
    for (int64_t i = 0; i < n; ++i) {
        const double inv = 1.0 / len[i];
        re[i * s + i] = (pr - w->diagonal[i]) * inv;
        im[i * s + i] = pi * inv;
        len[i] = -inv;                                     /* from here on: -1 / l_i */
    }
    for (int64_t j = 0; j < e; ++j) {
        const int64_t r = w->rows[j], at = r * s + w->cols[j];
        const double a = w->values[j] * len[r];            /* -a e^{-tau p}, row scaled */
        re[at] = a * fr[j];
        im[at] = a * fi[j];
    }
    /* LU with partial pivoting, in place */
    double det_re = 1.0, det_im = 0.0;
    double u2_min = INFINITY, u2_max = 0.0, u_min = INFINITY, u_max = 0.0;   /* |u|^2 in range, |u| out */
    int64_t det_exponent = 0;
    int swaps = 0;
    for (int64_t c = 0; c < n; ++c) {
        int64_t piv = c;
        double best = fabs(re[c * s + c]) + fabs(im[c * s + c]);
        for (int64_t r = c + 1; r < n; ++r) {
            const double size = fabs(re[r * s + c]) + fabs(im[r * s + c]);
            if (size > best) {
                best = size;
                piv = r;
            }
        }
        if (piv != c) {
            swaps ^= 1;
            swap_span(re + c * s + c, re + piv * s + c, n - c);
            swap_span(im + c * s + c, im + piv * s + c, n - c);
        }
        const double ur = re[c * s + c], ui = im[c * s + c];
        if (!(best > 0.0)) {                               /* an exactly zero (or NaN) pivot: det = 0 */
            phase[2 * t] = phase[2 * t + 1] = 0.0;
            scaled[t] = logabs[t] = -INFINITY;
            pivot_ratio[t] = 0.0;
            return 0;
        }
        /* the multipliers are a / u = (a inv) / divisor: inv = conj(u) / |u|^2 and divisor 1, or
           where |u|^2 would under- or overflow inv = 1 / x for x = u / best, and divisor best
           (as LAPACK divides rather than multiply by a reciprocal that would overflow) */
        double inv_r, inv_i, divisor = 1.0;
        const double u2 = ur * ur + ui * ui;
        if (u2 > 1e-300 && u2 < 1e300) {
            const double inv2 = 1.0 / u2;
            inv_r = ur * inv2;
            inv_i = -ui * inv2;
            u2_min = u2 < u2_min ? u2 : u2_min;
            u2_max = u2 > u2_max ? u2 : u2_max;
        } else {
            const double xr = ur / best, xi = ui / best, x2 = xr * xr + xi * xi;
            inv_r = xr / x2;
            inv_i = -xi / x2;
            divisor = best;
            const double u = best * sqrt(x2);
            u_min = u < u_min ? u : u_min;
            u_max = u > u_max ? u : u_max;
        }
        times(&det_re, &det_im, &det_exponent, ur, ui);
        for (int64_t r = c + 1; r < n; ++r) {
            double lr = re[r * s + c] * inv_r - im[r * s + c] * inv_i;
            double li = re[r * s + c] * inv_i + im[r * s + c] * inv_r;
            if (lr == 0.0 && li == 0.0)
                continue;
            if (divisor != 1.0) {
                lr /= divisor;
                li /= divisor;
            }
            double *rr = re + r * s, *ri = im + r * s;
            const double *cr = re + c * s, *ci = im + c * s;
            for (int64_t q = c + 1; q < n; ++q) {
                const double ar = cr[q], ai = ci[q];
                rr[q] -= lr * ar - li * ai;
                ri[q] -= lr * ai + li * ar;
            }
        }
    }
    /* the product lies within [2^-500, 2^500] in the 1-norm: its square neither under- nor overflows */
    const double size = sqrt(det_re * det_re + det_im * det_im);
    phase[2 * t] = (swaps ? -det_re : det_re) / size;
    phase[2 * t + 1] = (swaps ? -det_im : det_im) / size;
    const double log_det = log(size) + (double)det_exponent * 0.69314718055994530942;     /* ln 2 */
    scaled[t] = log_det;
    logabs[t] = log_det + log(lengths) + (double)lengths_exponent * 0.69314718055994530942;
    if (u2_max > 0.0) {
        const double lo = sqrt(u2_min), hi = sqrt(u2_max);
        u_min = lo < u_min ? lo : u_min;
        u_max = hi > u_max ? hi : u_max;
    }
    pivot_ratio[t] = u_min / u_max;
    return 0;
}

/* Two lanes of doubles, one per matrix: a point's and its companion's entries side by side, so
   that the two LUs run as one (SSE2 does both lanes in one instruction on every x86-64). */
typedef double lanes __attribute__((vector_size(16)));

/* Two columns' lanes, or four sines' arguments, at any lane's address (aligned as a lane): one
   256-bit operation in the AVX2 versions, two of 128 bits elsewhere. */
typedef double quad __attribute__((vector_size(32), aligned(16)));

/* The point p = pr + i pi and its companion p + s together: both matrices eliminated in lockstep
   with the point's pivots. The companion lies a difference-quotient step away, so the point's
   choice is as good for it to rounding; should its pivot fall below half the largest in its
   column all the same, or a pivot be zero or its square under- or overflow, this returns 1 and
   the caller evaluates the two apart with point(). Its two (n, n) arrays of lanes take the
   block's matrix space, which allocate() sizes for them; len holds both matrices' row lengths. */
WIDE_CLONES
static int pair(const work *w, double pr, double pi, const double *off, const double *fr, const double *fi,
                double qr, double qi, const double *off_q, const double *gr, const double *gi,
                int64_t t, int64_t tq, double *phase, double *scaled, double *logabs, double *pivot_ratio)
{
    const int64_t n = w->n, e = w->e, s = n;
    lanes *re = (lanes *)w->re, *im = re + n * s;
    double *len = w->len, *len_q = w->len + n;
    double lengths[2] = {1.0, 1.0}, zero = 0.0;
    int64_t lengths_exponent[2] = {0, 0};
    for (int64_t i = 0; i < n; ++i) {
        const double dr = pr - w->diagonal[i], dq = qr - w->diagonal[i];
        const double l = sqrt(dr * dr + pi * pi + off[i]), lq = sqrt(dq * dq + qi * qi + off_q[i]);
        if (!isfinite(l) || !isfinite(lq) || l < DBL_MIN || lq < DBL_MIN)
            return 1;
        times(&lengths[0], &zero, &lengths_exponent[0], l, 0.0);
        times(&lengths[1], &zero, &lengths_exponent[1], lq, 0.0);
        len[i] = -1.0 / l;
        len_q[i] = -1.0 / lq;
    }
    const lanes nought = {0.0, 0.0};
    for (int64_t q = 0; q < n * s; ++q)
        re[q] = im[q] = nought;
    for (int64_t i = 0; i < n; ++i) {
        const lanes x = {(pr - w->diagonal[i]) * -len[i], (qr - w->diagonal[i]) * -len_q[i]};
        const lanes y = {pi * -len[i], qi * -len_q[i]};
        re[i * s + i] = x;
        im[i * s + i] = y;
    }
    for (int64_t j = 0; j < e; ++j) {
        const int64_t r = w->rows[j], at = r * s + w->cols[j];
        const double a = w->values[j] * len[r], aq = w->values[j] * len_q[r];
        const lanes x = {a * fr[j], aq * gr[j]}, y = {a * fi[j], aq * gi[j]};
        re[at] = x;
        im[at] = y;
    }
    double det_re[2] = {1.0, 1.0}, det_im[2] = {0.0, 0.0}, u2_min[2] = {INFINITY, INFINITY}, u2_max[2] = {0.0, 0.0};
    int64_t det_exponent[2] = {0, 0};
    int swaps = 0;
    for (int64_t c = 0; c < n; ++c) {
        int64_t piv = c;
        double best = fabs(re[c * s + c][0]) + fabs(im[c * s + c][0]);
        double best_q = fabs(re[c * s + c][1]) + fabs(im[c * s + c][1]);
        for (int64_t r = c + 1; r < n; ++r) {
            const double size = fabs(re[r * s + c][0]) + fabs(im[r * s + c][0]);
            const double size_q = fabs(re[r * s + c][1]) + fabs(im[r * s + c][1]);
            if (size > best) {
                best = size;
                piv = r;
            }
            best_q = size_q > best_q ? size_q : best_q;
        }
        if (piv != c) {
            swaps ^= 1;
            swap_span((double *)(re + c * s + c), (double *)(re + piv * s + c), 2 * (n - c));
            swap_span((double *)(im + c * s + c), (double *)(im + piv * s + c), 2 * (n - c));
        }
        const lanes ur = re[c * s + c], ui = im[c * s + c];
        const lanes u2 = ur * ur + ui * ui;
        if (!(fabs(ur[1]) + fabs(ui[1]) >= 0.5 * best_q))      /* also a zero or NaN pivot */
            return 1;
        for (int k = 0; k < 2; ++k) {
            if (!(u2[k] > 1e-300 && u2[k] < 1e300))
                return 1;
            u2_min[k] = u2[k] < u2_min[k] ? u2[k] : u2_min[k];
            u2_max[k] = u2[k] > u2_max[k] ? u2[k] : u2_max[k];
            times(&det_re[k], &det_im[k], &det_exponent[k], ur[k], ui[k]);
        }
        const lanes inv_r = ur / u2, inv_i = -ui / u2;
        for (int64_t r = c + 1; r < n; ++r) {
            const lanes ar = re[r * s + c], ai = im[r * s + c];
            const lanes lr = ar * inv_r - ai * inv_i, li = ar * inv_i + ai * inv_r;
            if (lr[0] == 0.0 && li[0] == 0.0 && lr[1] == 0.0 && li[1] == 0.0)
                continue;
            lanes *rr = re + r * s, *ri = im + r * s;
            const lanes *cr = re + c * s, *ci = im + c * s;
            const quad lr2 = {lr[0], lr[1], lr[0], lr[1]}, li2 = {li[0], li[1], li[0], li[1]};
            int64_t q = c + 1;
            for (; q + 1 < n; q += 2) {
                const quad xr = *(const quad *)(cr + q), xi = *(const quad *)(ci + q);
                *(quad *)(rr + q) -= lr2 * xr - li2 * xi;
                *(quad *)(ri + q) -= lr2 * xi + li2 * xr;
            }
            if (q < n) {
                const lanes xr = cr[q], xi = ci[q];
                rr[q] -= lr * xr - li * xi;
                ri[q] -= lr * xi + li * xr;
            }
        }
    }
    const int64_t at[2] = {t, tq};
    for (int k = 0; k < 2; ++k) {
        const double size = sqrt(det_re[k] * det_re[k] + det_im[k] * det_im[k]);
        phase[2 * at[k]] = (swaps ? -det_re[k] : det_re[k]) / size;
        phase[2 * at[k] + 1] = (swaps ? -det_im[k] : det_im[k]) / size;
        const double log_det = log(size) + (double)det_exponent[k] * 0.69314718055994530942;
        scaled[at[k]] = log_det;
        logabs[at[k]] = log_det + log(lengths[k]) + (double)lengths_exponent[k] * 0.69314718055994530942;
        pivot_ratio[at[k]] = sqrt(u2_min[k] / u2_max[k]);
    }
    return 0;
}

/* The work arrays in one block, or NULL: the matrices (room for pair's two lanes), 2 n row
   lengths, 2 n sums of squares (off_sums) and 11 e link factors, in that order. */
static double *allocate(work *w, int64_t n, int64_t e, const double *diagonal, const int64_t *rows,
                        const int64_t *cols, const double *values)
{
    const size_t doubles = (size_t)(4 * n * n + 4 * n + 11 * e + 2) & ~(size_t)1;   /* 16-byte multiple */
    double *block = aligned_alloc(16, sizeof(double) * doubles);
    if (block != NULL) {
        w->n = n;
        w->e = e;
        w->diagonal = diagonal;
        w->values = values;
        w->rows = rows;
        w->cols = cols;
        w->re = block;
        w->im = block + n * n;
        w->len = block + 4 * n * n;
    }
    return block;
}

/* cos and sin of two arguments at once, |x| <= CIS_LIMIT, to within a few units in the last
   place: x = r + k pi / 2 with |r| <= pi / 4, k the nearest integer to 2 x / pi (the rounding of
   x 2 / pi + 1.5 2^52, whose low mantissa bits are k mod 4), and r = x - k pi / 2 in three steps
   by the leading 33 bits of pi / 2 and the next two 33, each product exact for |k| < 2^20
   (Cody and Waite's reduction); then the Taylor series of sin r to r^15 and of cos r to r^16
   (remainders below 5e-17 on |r| <= pi / 4) and the quadrant's swap and signs. glibc's scalar
   sincos took 70 % of the time of a point of 56 links whose factors are evaluated directly. */
#define CIS_LIMIT 1e6
typedef int64_t bits __attribute__((vector_size(32), aligned(16)));

/* the Taylor coefficients of (r - sin r) / r^3 and (cos r - 1 + r^2 / 2) / r^4 in r^2, highest
   first: 1/15!, -1/13!, ..., 1/3! and 1/16!, -1/14!, ..., 1/4! */
static const double SIN_TERMS[7] = {1.0 / 1307674368000.0, -1.0 / 6227020800.0, 1.0 / 39916800.0,
                                    -1.0 / 362880.0, 1.0 / 5040.0, -1.0 / 120.0, 1.0 / 6.0};
static const double COS_TERMS[7] = {1.0 / 20922789888000.0, -1.0 / 87178291200.0, 1.0 / 479001600.0,
                                    -1.0 / 3628800.0, 1.0 / 40320.0, -1.0 / 720.0, 1.0 / 24.0};

static inline void cis(const quad *arg, quad *cos_x, quad *sin_x)        /* by address: no vector ABI */
{
    const quad x = *arg;
    const quad shifter = {0x1.8p52, 0x1.8p52, 0x1.8p52, 0x1.8p52};
    const quad t = x * 0.63661977236758134308 + shifter;          /* 2 / pi */
    const bits quadrant = (bits)t;
    const quad k = t - shifter;
    const quad r = ((x - k * 0x1.921fb544p+0) - k * 0x1.0b4611a6p-34) - k * 0x1.3198a2ep-69;
    const quad r2 = r * r;
    /* sum_i c_i r2^(6 - i) for either series by Horner's rule */
    quad sin_sum = r2 * SIN_TERMS[0] + SIN_TERMS[1], cos_sum = r2 * COS_TERMS[0] + COS_TERMS[1];
    for (int i = 2; i < 7; i++) {
        sin_sum = sin_sum * r2 + SIN_TERMS[i];
        cos_sum = cos_sum * r2 + COS_TERMS[i];
    }
    const quad sin_r = r - r * r2 * sin_sum;
    const quad cos_r = 1.0 - 0.5 * r2 + r2 * r2 * cos_sum;
    /* cos(r + k pi/2), sin(r + k pi/2) for k mod 4 = 0..3: (c, s), (-s, c), (-c, -s), (s, -c) */
    const bits odd = -(quadrant & 1);
    const bits c = ((bits)cos_r & ~odd) | ((bits)sin_r & odd), s = ((bits)sin_r & ~odd) | ((bits)cos_r & odd);
    *cos_x = (quad)(c ^ (((quadrant + 1) & 2) << 62));
    *sin_x = (quad)(s ^ ((quadrant & 2) << 62));
}

/* re_j + i im_j = scale_j e^{-i tau_j y} for j < e (scale NULL: 1), by cis() four at a time, the
   last two of a group of fewer padded to four, where tau_max |y| <= CIS_LIMIT, else (and for an
   odd one out) by the C library. (A direct evaluation's sines and cosines took a third of its
   time two at a time.) */
WIDE_CLONES
static void turns(int64_t e, const double *delays, double tau_max, double y, const double *scale, double *re,
                  double *im)
{
    int64_t j = 0;
    if (tau_max * fabs(y) <= CIS_LIMIT) {
        while (j + 1 < e) {
            const int m = j + 3 < e ? 4 : 2;
            quad arg = {0.0, 0.0, 0.0, 0.0}, c, s;
            for (int k = 0; k < m; ++k)
                arg[k] = delays[j + k] * y;
            cis(&arg, &c, &s);
            for (int k = 0; k < m; ++k) {
                const double a = scale ? scale[j + k] : 1.0;
                re[j + k] = a * c[k];
                im[j + k] = -a * s[k];
            }
            j += m;
        }
    }
    for (; j < e; ++j) {
        const double arg = delays[j] * y;     /* compilers pair these into one sincos where they can */
        const double a = scale ? scale[j] : 1.0;
        re[j] = a * cos(arg);
        im[j] = -a * sin(arg);
    }
}

/* Points a direct evaluation may be followed by, each turned from the last by one rotation
   (rounding then drifts by ~1e-16 a point: at most ~1e-14). */
#define ROTATIONS 16

/* The factors e^{-tau_j p} of the points in turn. A side's first samples are evenly spaced: the
   points of a vertical side then differ by one step i h in Im p, and each point's factors are
   the last one's turned by e^{-i tau_j h}, two products instead of a sine and a cosine each.
   A step that differs from the kept one by delta with tau_max |delta| <= 1e-9 (the rounding of
   evenly spaced points) is the kept one times e^{-i tau_j delta} = 1 - i tau_j delta to 1e-18. */
typedef struct {
    double decay_at;        /* Re p that decay[] is for (NAN: none) */
    double last_pi;         /* Im p of the last point, on that line (NAN: none) */
    double step;            /* the step the rotations turn by, or a step seen once (NAN: none) */
    int turning;            /* whether rr, ri hold e^{-i tau_j step} */
    int64_t since;          /* points turned since the last direct evaluation */
    double tau_max;
    double *decay, *fr, *fi, *rr, *ri;
} phasors;

static void start(phasors *f, double *store, int64_t e, const double *delays)
{
    f->decay_at = f->last_pi = f->step = NAN;
    f->turning = 0;
    f->since = 0;
    f->tau_max = 0.0;
    for (int64_t j = 0; j < e; ++j)
        f->tau_max = delays[j] > f->tau_max ? delays[j] : f->tau_max;
    f->decay = store;
    f->fr = store + e;
    f->fi = store + 2 * e;
    f->rr = store + 3 * e;
    f->ri = store + 4 * e;
}

/* e^{-tau_j p} for every link into f->fr, f->fi; f->decay holds e^{-tau_j Re p}. */
static void factors(phasors *f, int64_t e, const double *delays, double pr, double pi)
{
    double *fr = f->fr, *fi = f->fi;
    if (!(pr == f->decay_at)) {
        for (int64_t j = 0; j < e; ++j)
            f->decay[j] = exp(-delays[j] * pr);
        f->decay_at = pr;
        f->last_pi = f->step = NAN;
        f->turning = 0;
    }
    const double h = pi - f->last_pi;         /* NAN after a new line */
    const double delta = h - f->step;
    const int near = fabs(delta) * f->tau_max <= 1e-9;
    if (near && f->since < ROTATIONS) {
        if (!f->turning) {
            turns(e, delays, f->tau_max, f->step, NULL, f->rr, f->ri);
            f->turning = 1;
        }
        for (int64_t j = 0; j < e; ++j) {
            double ur = f->rr[j], ui = f->ri[j];
            if (delta != 0.0) {                   /* times 1 - i tau_j delta */
                const double c = delays[j] * delta;
                const double nr = ur + ui * c;
                ui -= ur * c;
                ur = nr;
            }
            const double nr = fr[j] * ur - fi[j] * ui;
            fi[j] = fr[j] * ui + fi[j] * ur;
            fr[j] = nr;
        }
        ++f->since;
    } else {
        turns(e, delays, f->tau_max, pi, f->decay, fr, fi);
        f->since = 0;
        if (!near) {                              /* a new step: kept, turned by from its next repeat */
            f->step = h;
            f->turning = 0;
        }
    }
    f->last_pi = pi;
}

/* g_j = f_j u_j for j < e, complex as (re, im): apart in memory, which lets the compiler take
   two at a time (the companions' factors took a seventh of a pair's time one by one) */
static void rotate(int64_t e, const double *restrict fr, const double *restrict fi, const double *restrict ur,
                   const double *restrict ui, double *restrict gr, double *restrict gi)
{
    for (int64_t j = 0; j < e; ++j) {
        gr[j] = fr[j] * ur[j] - fi[j] * ui[j];
        gi[j] = fr[j] * ui[j] + fi[j] * ur[j];
    }
}

/* Returns -1, or the index of the first point whose row lengths overflow (or are NaN): the
   caller names it (-2: out of memory). p is (k,) complex as (re, im) pairs; phase (k,) complex
   likewise; scaled (k,) is log |det| of the scaled matrix, logabs (k,) log |det M(p)|. */
int64_t dc_log_det(int64_t n, int64_t e, const double *diagonal, const int64_t *rows, const int64_t *cols,
                   const double *values, const double *delays, int64_t k, const double *p,
                   double *phase, double *scaled, double *logabs, double *pivot_ratio)
{
    work w;
    double *block = allocate(&w, n, e, diagonal, rows, cols, values);
    if (block == NULL)
        return -2;
    phasors f;
    double *off = w.len + 2 * n;
    double off_at = NAN;                     /* the Re p off holds the sums for */
    start(&f, off + 2 * n, e, delays);
    int64_t failed = -1;
    for (int64_t t = 0; t < k && failed < 0; ++t) {
        factors(&f, e, delays, p[2 * t], p[2 * t + 1]);
        if (!(f.decay_at == off_at)) {
            off_sums(&w, f.decay, off);
            off_at = f.decay_at;
        }
        if (point(&w, p[2 * t], p[2 * t + 1], off, f.fr, f.fi, t, phase, scaled, logabs, pivot_ratio))
            failed = t;
    }
    free(block);
    return failed;
}

/* The same at the 2 k points p_0 .. p_{k-1}, p_0 + s_0 .. p_{k-1} + s_{k-1} (outputs (2 k,)
   in that order; s (k,) complex). Returns -1, -2 (out of memory) or -3 when some row lengths
   overflow: the caller then finds the first such point in that order itself. */
int64_t dc_log_det_pairs(int64_t n, int64_t e, const double *diagonal, const int64_t *rows, const int64_t *cols,
                         const double *values, const double *delays, int64_t k, const double *p, const double *s,
                         double *phase, double *scaled, double *logabs, double *pivot_ratio)
{
    work w;
    double *block = allocate(&w, n, e, diagonal, rows, cols, values);
    if (block == NULL)
        return -2;
    phasors f;
    double *off = w.len + 2 * n, *off_step = off + n;
    double off_at = NAN;
    start(&f, off + 2 * n, e, delays);
    const double *decay = f.decay, *fr = f.fr, *fi = f.fi;
    double *gm = f.ri + e, *gr = gm + e, *gi = gr + e;
    double *sm = gi + e, *sre = sm + e, *sim = sre + e;       /* e^{-tau_j s}: modulus, re, im */
    double step_re = NAN, step_im = NAN;
    int64_t failed = -1;
    for (int64_t t = 0; t < k && failed == -1; ++t) {
        const double pr = p[2 * t], pi = p[2 * t + 1], sr = s[2 * t], si = s[2 * t + 1];
        factors(&f, e, delays, pr, pi);
        if (!(f.decay_at == off_at)) {
            off_sums(&w, decay, off);
            off_at = f.decay_at;
        }
        if (!(sr == step_re && si == step_im)) {
            for (int64_t j = 0; j < e; ++j)
                sm[j] = exp(-delays[j] * sr);
            turns(e, delays, f.tau_max, si, sm, sre, sim);
            step_re = sr;
            step_im = si;
        }
        rotate(e, fr, fi, sre, sim, gr, gi);
        /* a step along a vertical side leaves the moduli, and so the sums, as they are */
        if (sr != 0.0) {
            for (int64_t j = 0; j < e; ++j)
                gm[j] = decay[j] * sm[j];
            off_sums(&w, gm, off_step);
        }
        const double *off_q = sr != 0.0 ? off_step : off;
        if (!pair(&w, pr, pi, off, fr, fi, pr + sr, pi + si, off_q, gr, gi, t, k + t, phase, scaled, logabs,
                  pivot_ratio))
            continue;
        if (point(&w, pr, pi, off, fr, fi, t, phase, scaled, logabs, pivot_ratio) ||
            point(&w, pr + sr, pi + si, off_q, gr, gi, k + t, phase, scaled, logabs, pivot_ratio))
            failed = -3;
    }
    free(block);
    return failed;
}
