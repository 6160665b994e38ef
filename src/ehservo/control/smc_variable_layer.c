/* C of law "smc-variable-layer" (ehservo.control.smc_variable_layer.step): docs/c-export.md.
   s->state: phi, started. */
/* ehservo check: p->lambda_phi > 0.0 && p->beta_d > 0.0 ; smc-variable-layer.lambda_phi > 0, beta_d > 0 */
static inline double UNIT_switching_gain(double x, double v, double a, double u_hat, double K0, double k_F,
                                         double k_U, double delta, const PFX_design *d)
{
    return K0 + k_F * delta * (fabs(d->a1 * x) + fabs(d->a2 * v) + fabs(d->a3 * a)) + k_U * fabs(u_hat);
}

static inline double UNIT_balance_update(double phi, double K_d, double lambda_phi, double beta_d, double decay_up,
                                         double decay_down)
{
    const double target = beta_d * K_d / lambda_phi;
    const double decay = K_d >= lambda_phi * phi / beta_d ? decay_up : decay_down;
    return target + (phi - target) * decay;
}

static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    const PFX_design *d = &p->design;
    double u_sw0;
    double S;
    double b_hat;
    const double u_eq = ehs_smc_law(m->e1, m->e2, m->e3, m->x, m->v, m->a, m->j_d, m->p_L, ehs_sign_of(m->u_prev),
                                    0.0, p->lam, 1.0, 0, p->b_hat_factor, d, &u_sw0, &S, &b_hat);
    /* along the reference the errors vanish: u_hat(x_d) = -f_hat(x_d) + jerk_d */
    const double K_d = UNIT_switching_gain(m->x_d, m->v_d, m->a_d, -ehs_f_hat(m->x_d, m->v_d, m->a_d, d) + m->j_d,
                                           p->K0, p->k_F, p->k_U, p->delta, d);
    double phi;
    double K_x;
    double K_bar;
    double u_sw;
    if (s->state[1] == 0.0) {
        s->state[0] = p->beta_d * K_d / p->lambda_phi;
        s->state[1] = 1.0;
    }
    phi = s->state[0];
    K_x = UNIT_switching_gain(m->x, m->v, m->a, b_hat * u_eq, p->K0, p->k_F, p->k_U, p->delta, d);
    K_bar = ehs_max2(K_x - K_d + p->lambda_phi * phi / p->beta_d, 0.0);
    u_sw = -K_bar / b_hat * ehs_switch(S / phi, (int)p->switching);
    s->state[0] = UNIT_balance_update(phi, K_d, p->lambda_phi, p->beta_d, p->decay_up, p->decay_down);
    sig[0] = S;
    sig[1] = phi;
    sig[2] = K_bar;
    sig[3] = u_eq;
    sig[4] = u_sw;
    sig[5] = b_hat;
    return u_eq + u_sw;
}
