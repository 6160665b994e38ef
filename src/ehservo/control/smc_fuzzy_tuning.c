/* C of law "smc-fuzzy-tuning" (ehservo.control.smc_fuzzy_tuning.step): docs/c-export.md.
   s->state: S of the previous sample, started. */
/* ehservo check: p->Ts > 0.0 ; smc-fuzzy-tuning.Ts > 0 */
/* ehservo check: p->fz.n_inputs == 2 ; smc-fuzzy-tuning.fz has two inputs */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    double u_sw0;
    double S;
    double b_hat;
    const double u_eq = ehs_smc_law(m->e1, m->e2, m->e3, m->x, m->v, m->a, m->j_d, m->p_L, ehs_sign_of(m->u_prev),
                                    0.0, p->lam, 1.0, 0, p->b_hat_factor, &p->design, &u_sw0, &S, &b_hat);
    const double S_rate = s->state[1] != 0.0 ? (S - s->state[0]) / p->Ts : 0.0;
    double A;
    double sg;
    double R;
    double alpha;
    double K;
    double phi;
    double u_sw;
    s->state[0] = S;
    s->state[1] = 1.0;
    /* tuning factor alpha = Phi(|S|/S_n, sgn(S) dS/dt / R_n), inputs clipped, output in [0, 1] */
    A = ehs_min2(fabs(S) / p->S_n, 1.0);
    sg = S > 0.0 ? 1.0 : (S < 0.0 ? -1.0 : 0.0);
    R = ehs_min2(ehs_max2(sg * S_rate / p->R_n, -1.0), 1.0);
    alpha = ehs_min2(ehs_max2(ehs_fz_infer2(&p->fz, p->fz_ftab, p->fz_itab, s->fz_work, A, R), 0.0), 1.0);
    K = p->K_min + alpha * p->K_span;
    phi = p->phi_min + alpha * p->phi_span;
    u_sw = -K / b_hat * ehs_switch(S / phi, (int)p->switching);
    sig[0] = S;
    sig[1] = alpha;
    sig[2] = K;
    sig[3] = phi;
    sig[4] = u_eq;
    sig[5] = u_sw;
    sig[6] = b_hat;
    return u_eq + u_sw;
}
