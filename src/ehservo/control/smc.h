/* C of the sliding-mode helpers of ehservo.control.smc, shared by the SMC family (smc, stsmc,
   smc-variable-layer, smc-integral, smc-fuzzy-pd, smc-fuzzy-tuning, arc, adrc). A line-by-line port:
   the same IEEE operations in the same order as the compiled Python. a token @ NAME @ (no spaces) is the number
   ehservo.control.smc.NAME; PFX_ the export prefix (docs/c-export.md). */

/* switching function of S/phi: @TANH@ tanh (20), @SAT@ sat, @SGN@ sgn (14) (ehservo.control.smc.switch) */
static inline double ehs_switch(double s, int kind)
{
    if (kind == @TANH@) {
        return tanh(s);
    }
    if (kind == @SAT@) {
        return ehs_min2(ehs_max2(s, -1.0), 1.0);
    }
    return s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0);
}

/* sgn(u), sgn(0) = 0 (ehservo.control.smc.sign_of) */
static inline double ehs_sign_of(double u)
{
    return u > 0.0 ? 1.0 : (u < 0.0 ? -1.0 : 0.0);
}

/* u_eq [V] of eqs. (10), (12), (20); *u_sw [V], *S [m/s^2], *b_hat [m/(s^3 V)] (ehservo.control.smc.smc_law) */
static inline double ehs_smc_law(double e1, double e2, double e3, double x, double v, double a, double jerk_d,
                                 double P_L, double sgn_xv, double K, double lam, double phi, int switching,
                                 double b_hat_factor, const PFX_design *d, double *u_sw, double *S, double *b_hat)
{
    const double s = lam * lam * e1 + 2.0 * lam * e2 + e3;
    const double b = b_hat_factor * ehs_control_gain(P_L, sgn_xv, d);
    const double u_eq = (-lam * lam * e2 - 2.0 * lam * e3 - ehs_f_hat(x, v, a, d) + jerk_d) / b;
    *u_sw = -K / b * ehs_switch(s / phi, switching);
    *S = s;
    *b_hat = b;
    return u_eq;
}
