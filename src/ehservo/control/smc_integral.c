/* C of law "smc-integral" (ehservo.control.smc_integral.step): docs/c-export.md. s->state[0] = sigma. */
/* ehservo check: p->phi > 0.0 ; smc-integral.phi > 0 */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    double u_sw0;
    double S0;
    double b_hat;
    const double u_eq = ehs_smc_law(m->e1, m->e2, m->e3, m->x, m->v, m->a, m->j_d, m->p_L, ehs_sign_of(m->u_prev),
                                    0.0, p->lam, p->phi, 0, p->b_hat_factor, &p->design, &u_sw0, &S0, &b_hat);
    const double sigma = s->state[0];
    const double sv = S0 + p->k_i * sigma;
    const double u_sw = -p->K / b_hat * ehs_switch(sv / p->phi, (int)p->switching);
    /* conditional integrator: exact for the held input */
    s->state[0] = p->decay * sigma + p->gain * p->phi * ehs_min2(ehs_max2(sv / p->phi, -1.0), 1.0);
    sig[0] = sv;
    sig[1] = S0;
    sig[2] = sigma;
    sig[3] = u_eq;
    sig[4] = u_sw;
    sig[5] = b_hat;
    return u_eq + u_sw;
}
