/* C of law "smc-fuzzy-pd" (ehservo.control.smc_fuzzy_pd.step): docs/c-export.md. */
/* ehservo check: p->phi > 0.0 ; smc-fuzzy-pd.phi > 0 */
/* ehservo check: p->fz.n_inputs == 2 ; smc-fuzzy-pd.fz has two inputs */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    double u_sw;
    double S;
    double b_hat;
    const double u_eq = ehs_smc_law(m->e1, m->e2, m->e3, m->x, m->v, m->a, m->j_d, m->p_L, ehs_sign_of(m->u_prev),
                                    p->K, p->lam, p->phi, (int)p->switching, p->b_hat_factor, &p->design, &u_sw, &S,
                                    &b_hat);
    /* fuzzy PD: u_fpd = -N_u*Phi(clip(N_e1 e1), clip(N_e2 e2)) */
    const double E = ehs_min2(ehs_max2(p->N_e1 * m->e1, -1.0), 1.0);
    const double CE = ehs_min2(ehs_max2(p->N_e2 * m->e2, -1.0), 1.0);
    const double u_fpd = -p->N_u * ehs_fz_infer2(&p->fz, p->fz_ftab, p->fz_itab, s->fz_work, E, CE);
    sig[0] = S;
    sig[1] = u_eq;
    sig[2] = u_sw;
    sig[3] = u_fpd;
    sig[4] = b_hat;
    return u_eq + u_sw + u_fpd;
}
