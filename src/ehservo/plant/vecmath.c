/* C of ehservo/plant/vecmath.py: the exp and tanh the plant's friction calls (vectorisable in the Monte Carlo
   lanes; plain arithmetic, a floor and a bit cast). A part of the plant models' C.

   A line-by-line port of the compiled Python: the same IEEE double operations in the same order (the Taylor
   polynomial's coefficients as the same quotients 1.0 / n, folded exactly by either compiler), the bit cast
   of 2^-k as a 64-bit integer's bits, so exp_nonpos and tanh give vecmath.py's results bit for bit, not
   libm's. */
#include <stdint.h>

/* vecmath._expm1_reduced: exp(r) - 1 for |r| <= ln(2)/2, Taylor to degree 13 */
static inline double PLANT_expm1_reduced(double r)
{
    return r * (1.0 + r * (1.0 / 2 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120 + r * (
        1.0 / 720 + r * (1.0 / 5040 + r * (1.0 / 40320 + r * (1.0 / 362880 + r * (
            1.0 / 3628800 + r * (1.0 / 39916800 + r * (1.0 / 479001600 + r * (1.0 / 6227020800)))))))))))));
}

/* the double whose bits are those of the integer b (numpy's int64.view(float64)) */
static inline double PLANT_bits_to_double(int64_t b)
{
    double d;
    memcpy(&d, &b, sizeof d);
    return d;
}

/* vecmath._reduce: x = -k ln 2 + r, |r| <= ln(2)/2, for EXP_MIN_ARG <= x <= 0; *s = 2^-k (NaN stays in r) */
static inline double PLANT_reduce(double x, double *s)
{
    const double kf = -floor(x * @INV_LN2@ + 0.5);
    const double r = (x + kf * @LN2_HI@) + kf * @LN2_LO@;
    const int64_t k = kf == kf ? (int64_t)kf : 0; /* NaN: any k, r carries the NaN */
    /* 2^-k as 2^-k1 2^-k2 with both factors normal: their product is exact down to 2^-1074 */
    const int64_t k1 = @_K1_MAX@ < k ? @_K1_MAX@ : k; /* Python's min(k, _K1_MAX) */
    *s = PLANT_bits_to_double((1023 - k1) << 52) * PLANT_bits_to_double((1023 - (k - k1)) << 52);
    return r;
}

/* vecmath.exp_nonpos: exp(x) for x <= 0 (NaN for NaN) */
static inline double PLANT_exp_nonpos(double x)
{
    double s, r;
    x = x < @EXP_MIN_ARG@ ? @EXP_MIN_ARG@ : x;
    r = PLANT_reduce(x, &s);
    return (1.0 + PLANT_expm1_reduced(r)) * s;
}

/* vecmath.expm1_nonpos: exp(x) - 1 for x <= 0, no cancellation near 0 */
static inline double PLANT_expm1_nonpos(double x)
{
    double s, r, q;
    x = x < @EXP_MIN_ARG@ ? @EXP_MIN_ARG@ : x;
    r = PLANT_reduce(x, &s);
    q = PLANT_expm1_reduced(r);
    return (s - 1.0) + s * q;
}

/* vecmath.tanh: sgn(y) (1 - e^(-2|y|))/(1 + e^(-2|y|)) via expm1 */
static inline double PLANT_tanh(double y)
{
    const double e = PLANT_expm1_nonpos(-2.0 * fabs(y));
    return copysign(-e / (2.0 + e), y);
}
