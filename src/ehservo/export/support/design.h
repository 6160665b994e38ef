/* ehservo C support: the design model (5): b(P_L) and f_hat (ehservo.plant.design). Included by the assembler (ehservo.export.c_units) when a unit's C
   calls one of its ehs_ functions; PFX_ becomes the export prefix, a token @ NAME @ (no spaces) a number of the Python package. */
/* sgn(dp)*sqrt(|dp|), linear for |dp| < dp_lam (ehservo.plant.valve.signed_sqrt) */
static inline double ehs_signed_sqrt(double dp, double dp_lam)
{
    const double a = fabs(dp);
    if (a >= dp_lam) {
        return copysign(sqrt(a), dp);
    }
    return dp / sqrt(dp_lam);
}

/* b of (5) [m/(s^3 V)] at load pressure P_L [Pa] and valve-opening sign sgn_xv
   (ehservo.plant.design.control_gain) */
static inline double ehs_control_gain(double P_L, double sgn_xv, const PFX_design *d)
{
    double root = ehs_signed_sqrt(d->P_s - sgn_xv * P_L, d->dp_lam);
    root = ehs_max2(root, sqrt(d->dp_lam) * @B_FLOOR@);
    return d->b_gain * root / d->sqrt_rho;
}

/* the known dynamics f = -a1 x - a2 v - a3 a [m/s^3] of (5) (ehservo.plant.design.f_hat) */
static inline double ehs_f_hat(double x, double v, double a, const PFX_design *d)
{
    return -d->a1 * x - d->a2 * v - d->a3 * a;
}
