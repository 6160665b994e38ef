/* C of estimator "eso" (ehservo.estimators.eso.step): docs/c-export.md. Current discrete ESO.
   s->state: z (4), started, p_L of the previous sample; p->Phi is 4x4 row-major. */
static void UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_channels *c, double u, double *sig,
                      PFX_estimate *e)
{
    double *st = s->state;
    double innovation = 0.0;
    double x;
    double v;
    double a;
    double d;
    double p_L;
    if (st[@STARTED@] == 0.0) {
        st[0] = c->x;
        st[1] = 0.0;
        st[2] = 0.0;
        st[3] = 0.0;
        st[@STARTED@] = 1.0;
    } else {
        const double *P = p->Phi;
        double w;
        double z0;
        double z1;
        double z2;
        double z3;
        double x_pred;
        if (p->model == @DESIGN@) {
            w = ehs_control_gain(st[@P_PREV@], ehs_sign_of(u), &p->design) * u;
        } else {
            w = p->b0 * u;
        }
        z0 = st[0];
        z1 = st[1];
        z2 = st[2];
        z3 = st[3];
        x_pred = P[0] * z0 + P[1] * z1 + P[2] * z2 + P[3] * z3 + p->Gam[0] * w;
        innovation = c->x - x_pred;
        st[0] = x_pred + p->L[0] * innovation;
        for (int i = 1; i < 4; ++i) {
            st[i] = (P[4 * i] * z0 + P[4 * i + 1] * z1 + P[4 * i + 2] * z2 + P[4 * i + 3] * z3 + p->Gam[i] * w
                     + p->L[i] * innovation);
        }
    }
    x = st[0];
    v = st[1];
    a = st[2];
    d = st[3];
    if (p->use_p_L != 0.0) {
        p_L = c->p_L;
    } else { /* force balance of the design model, friction and load unknown */
        p_L = (p->design.m * a + p->design.k * x) / p->design.A;
    }
    st[@P_PREV@] = p_L;
    sig[0] = d;
    sig[1] = innovation;
    e->x = x;
    e->v = v;
    e->a = a;
    e->p_L = p_L;
    e->d = d;
}
