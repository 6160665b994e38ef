/* C of law "adrc" (ehservo.control.adrc.step): docs/c-export.md. a token @ NAME @ (no spaces) is ehservo.control.adrc.NAME. */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    double b_hat;
    double f_known;
    double u_fb;
    double u_ff;
    double u_d;
    (void)s;
    if ((int)p->model == @DESIGN@) {
        b_hat = ehs_control_gain(m->p_L, ehs_sign_of(m->u_prev), &p->design);
        if ((int)p->placement == @CONTINUOUS@) {
            f_known = ehs_f_hat(m->x, m->v, m->a, &p->design);
        } else {
            f_known = ehs_f_hat(m->x_d, m->v_d, m->a_d, &p->design);
        }
    } else {
        b_hat = p->b0;
        f_known = 0.0;
    }
    u_fb = -(p->g1 * m->e1 + p->g2 * m->e2 + p->g3 * m->e3) / b_hat;
    u_ff = (m->j_d - f_known) / b_hat;
    u_d = -m->d / b_hat;
    sig[0] = u_fb;
    sig[1] = u_ff;
    sig[2] = u_d;
    sig[3] = b_hat;
    return ehs_min2(ehs_max2(u_fb + u_ff + u_d, -p->u_max), p->u_max);
}
