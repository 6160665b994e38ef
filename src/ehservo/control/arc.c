/* C of law "arc" (ehservo.control.arc.step): docs/c-export.md. s->state: theta_a1, theta_a2, theta_a3,
   theta_b, d_hat (in that order, as the Python state). a token @ NAME @ (no spaces) is ehservo.control.arc.NAME. */
/* ehservo check: p->th_min[3] > 0.0 ; arc: theta_b's lower bound > 0 (b_min > 0) */
/* ehservo check: p->eps > 0.0 ; arc.eps > 0 */
static inline double UNIT_adapt(double theta, double rate, double lo, double hi, double Ts)
{
    /* Yao's discontinuous projection, then the clamp to [lo, hi] */
    const double r = ((theta >= hi && rate > 0.0) || (theta <= lo && rate < 0.0)) ? 0.0 : rate;
    return ehs_min2(ehs_max2(theta + Ts * r, lo), hi);
}

static inline double UNIT_robust_term(double z, double h, double eps, double b_min, int kind)
{
    if (kind == @QUADRATIC@) {
        return -h * h * z / (4.0 * eps * b_min);
    }
    return -h / b_min * tanh(@KAPPA_TANH@ * h * z / eps);
}

static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    double *st = s->state;
    const double *lo = p->th_min;
    const double *hi = p->th_max;
    const double *gm = p->gamma;
    PFX_design est = p->design; /* the design model with the estimated a1, a2, a3 (scaled_design) */
    double u_sw0;
    double z;
    double b_hat;
    double u_eq;
    double d_hat;
    double u_a;
    double g;
    double b_min;
    double phi1;
    double phi2;
    double phi3;
    double phi_b;
    double h;
    double u_s1;
    double u_s2;
    est.a1 = st[0] * p->design.a1;
    est.a2 = st[1] * p->design.a2;
    est.a3 = st[2] * p->design.a3;
    u_eq = ehs_smc_law(m->e1, m->e2, m->e3, m->x, m->v, m->a, m->j_d, m->p_L, ehs_sign_of(m->u_prev), 0.0, p->lam,
                       1.0, 0, st[3], &est, &u_sw0, &z, &b_hat);
    d_hat = st[4];
    u_a = u_eq - d_hat / b_hat;
    g = b_hat / st[3];
    b_min = lo[3] * g;
    phi1 = ehs_f_hat(m->x, m->v, m->a, &p->only_a1);
    phi2 = ehs_f_hat(m->x, m->v, m->a, &p->only_a2);
    phi3 = ehs_f_hat(m->x, m->v, m->a, &p->only_a3);
    phi_b = g * u_a;
    h = p->delta_d + (hi[0] - lo[0]) * fabs(phi1) + (hi[1] - lo[1]) * fabs(phi2) + (hi[2] - lo[2]) * fabs(phi3)
        + (hi[3] - lo[3]) * fabs(phi_b) + (hi[4] - lo[4]);
    u_s1 = -p->k_s * z / b_min;
    u_s2 = UNIT_robust_term(z, h, p->eps, b_min, (int)p->robust);
    sig[0] = z;
    sig[1] = u_a;
    sig[2] = u_s1;
    sig[3] = u_s2;
    sig[4] = b_hat;
    sig[5] = h;
    sig[6] = st[0];
    sig[7] = st[1];
    sig[8] = st[2];
    sig[9] = st[3];
    sig[10] = d_hat;
    st[0] = UNIT_adapt(st[0], gm[0] * phi1 * z, lo[0], hi[0], p->Ts);
    st[1] = UNIT_adapt(st[1], gm[1] * phi2 * z, lo[1], hi[1], p->Ts);
    st[2] = UNIT_adapt(st[2], gm[2] * phi3 * z, lo[2], hi[2], p->Ts);
    st[3] = UNIT_adapt(st[3], gm[3] * phi_b * z, lo[3], hi[3], p->Ts);
    st[4] = UNIT_adapt(d_hat, gm[4] * z, lo[4], hi[4], p->Ts); /* its regressor is 1 */
    return u_a + u_s1 + u_s2;
}
