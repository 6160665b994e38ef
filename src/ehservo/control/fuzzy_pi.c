/* C of law "fuzzy-pi" (ehservo.control.fuzzy_pi.step): docs/c-export.md. s->state[0] = u_fb; the fuzzy
   system fz by exact Mamdani inference, or the lookup table tab_* when table_n > 0. */
/* ehservo check: p->fuzzy_every >= 1.0 ; fuzzy_pi.fuzzy_every >= 1 */
/* ehservo check: p->u_fb_max >= 0.0 ; fuzzy_pi.u_fb_max >= 0 */
/* ehservo check: p->table_n > 0.0 || p->fz.n_inputs == 2 ; fuzzy_pi.fz has two inputs */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    if ((long long)m->k % (long long)p->fuzzy_every == 0) {
        if (p->table_n > 0.0) {
            const int n = (int)p->table_n;
            const double du = ehs_interp2(p->tab_e1, n, p->tab_e2, n, p->tab_du, m->e1, m->e2);
            s->state[0] = ehs_min2(ehs_max2(s->state[0] + du, -p->u_fb_max), p->u_fb_max);
        } else {
            const double E = ehs_min2(ehs_max2(p->N_e1 * m->e1, p->E_lo), p->E_hi);
            const double CE = ehs_min2(ehs_max2(p->N_e2 * m->e2, p->CE_lo), p->CE_hi);
            const double du = ehs_fz_infer2(&p->fz, p->fz_ftab, p->fz_itab, s->fz_work, E, CE);
            s->state[0] = ehs_min2(ehs_max2(s->state[0] + p->N_du * du, -p->u_fb_max), p->u_fb_max);
        }
    }
    sig[0] = s->state[0];
    return s->state[0];
}
