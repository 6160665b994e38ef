/* C of law "smc" (ehservo.control.smc.step): docs/c-export.md, "add C to your law".
   p: the compiled SMCParams field by field; s->state: the law's state (none); m: the Meas; sig: S, u_eq,
   u_sw, b_hat. */
/* ehservo check: p->phi > 0.0 ; smc.phi > 0 */
/* ehservo check: p->b_hat_factor > 0.0 ; smc.b_hat_factor > 0 */
/* ehservo check: p->switching >= 0.0 && p->switching <= 2.0 ; smc.switching is 0, 1 or 2 */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    double u_sw;
    double S;
    double b_hat;
    double u_eq = ehs_smc_law(m->e1, m->e2, m->e3, m->x, m->v, m->a, m->j_d, m->p_L, ehs_sign_of(m->u_prev), p->K,
                              p->lam, p->phi, (int)p->switching, p->b_hat_factor, &p->design, &u_sw, &S, &b_hat);
    (void)s;
    if (p->dob != 0.0) { /* disturbance observer: -d_hat/b_hat in u_eq */
        u_eq -= m->d / b_hat;
    }
    sig[0] = S;
    sig[1] = u_eq;
    sig[2] = u_sw;
    sig[3] = b_hat;
    return u_eq + u_sw;
}
