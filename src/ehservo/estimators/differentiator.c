/* C of estimator "differentiator" (ehservo.estimators.differentiator.step): docs/c-export.md.
   s->state: x_hat, v_hat, a_hat, started; p->dmat: Ad (3x3 row-major), Bd (3). */
static void UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_channels *c, double u, double *sig,
                      PFX_estimate *e)
{
    double *xf = s->state;
    (void)u;
    (void)sig;
    if (xf[@STARTED@] == 0.0) { /* at rest at the first measurement */
        xf[0] = c->x;
        xf[1] = 0.0;
        xf[2] = 0.0;
    } else {
        const double *d = p->dmat;
        const double x0 = xf[0];
        const double x1 = xf[1];
        const double x2 = xf[2];
        xf[0] = d[0] * x0 + d[1] * x1 + d[2] * x2 + d[9] * c->x;
        xf[1] = d[3] * x0 + d[4] * x1 + d[5] * x2 + d[10] * c->x;
        xf[2] = d[6] * x0 + d[7] * x1 + d[8] * x2 + d[11] * c->x;
    }
    xf[@STARTED@] = 1.0;
    e->x = c->x;
    e->v = xf[1];
    e->a = xf[2];
    e->p_L = c->p_L;
    e->d = 0.0;
}
