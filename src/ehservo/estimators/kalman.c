/* C of estimator "kalman" (ehservo.estimators.kalman.step): docs/c-export.md. Steady-state current Kalman
   filter: predict the last posterior with the applied u [V], correct with sample k. s->state: x, v, a, F,
   started. */
static void UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_channels *c, double u, double *sig,
                      PFX_estimate *e)
{
    double *st = s->state;
    const double *h = p->h_p;
    const double *k = p->gain;
    double w = 1.0;
    double z0;
    double z1;
    double z2;
    double z3;
    double innov_x;
    double innov_p = 0.0;
    double p_L_hat;
    double d_hat;
    if (st[@STARTED@] == 0.0) { /* k = 0: x measured, v = a = F = 0, not corrected */
        z0 = c->x;
        z1 = 0.0;
        z2 = 0.0;
        z3 = 0.0;
        w = 0.0;
    } else {
        const double x = st[0];
        const double v = st[1];
        const double a = st[2];
        const double F = st[3];
        const double p_L = h[0] * x + h[1] * v + h[2] * a + h[3] * F;
        const double bu = ehs_control_gain(p_L, ehs_sign_of(u), &p->design) * u;
        const double *f = p->phi;
        const double *g = p->gamma;
        z0 = f[0] * x + f[1] * v + f[2] * a + f[3] * F + g[0] * bu;
        z1 = f[4] * x + f[5] * v + f[6] * a + f[7] * F + g[1] * bu;
        z2 = f[8] * x + f[9] * v + f[10] * a + f[11] * F + g[2] * bu;
        z3 = f[12] * x + f[13] * v + f[14] * a + f[15] * F + g[3] * bu;
    }
    innov_x = c->x - z0;
    if (p->use_p != 0.0) {
        innov_p = c->p_L - (h[0] * z0 + h[1] * z1 + h[2] * z2 + h[3] * z3);
    }
    st[0] = z0 + w * (k[0] * innov_x + k[1] * innov_p);
    st[1] = z1 + w * (k[2] * innov_x + k[3] * innov_p);
    st[2] = z2 + w * (k[4] * innov_x + k[5] * innov_p);
    st[3] = z3 + w * (k[6] * innov_x + k[7] * innov_p);
    st[@STARTED@] = 1.0;
    p_L_hat = h[0] * st[0] + h[1] * st[1] + h[2] * st[2] + h[3] * st[3];
    d_hat = p->d_per_F * st[3];
    sig[0] = st[3];
    sig[1] = d_hat;
    sig[2] = innov_x;
    sig[3] = innov_p;
    e->x = st[0];
    e->v = st[1];
    e->a = st[2];
    e->p_L = p_L_hat;
    e->d = d_hat;
}
