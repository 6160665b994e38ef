/* C of law "stsmc" (ehservo.control.super_twisting.step): docs/c-export.md. s->state[0] = w. */
/* ehservo check: p->b_hat_factor > 0.0 ; stsmc.b_hat_factor > 0 */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    double u_sw0;
    double S;
    double b_hat;
    const double u_eq = ehs_smc_law(m->e1, m->e2, m->e3, m->x, m->v, m->a, m->j_d, m->p_L, ehs_sign_of(m->u_prev),
                                    0.0, p->lam, 1.0, 0, p->b_hat_factor, &p->design, &u_sw0, &S, &b_hat);
    const double w = s->state[0];
    /* forward-Euler super-twisting (super_twisting_explicit) */
    const double sg = S > 0.0 ? 1.0 : (S < 0.0 ? -1.0 : 0.0);
    const double v = -p->k1 * sqrt(fabs(S)) * sg + w;
    const double w_new = w - p->Ts * p->k2 * sg;
    double u_sw;
    s->state[0] = ehs_min2(ehs_max2(w_new, -p->w_max), p->w_max);
    u_sw = v / b_hat;
    sig[0] = S;
    sig[1] = w;
    sig[2] = u_eq;
    sig[3] = u_sw;
    sig[4] = b_hat;
    return u_eq + u_sw;
}
