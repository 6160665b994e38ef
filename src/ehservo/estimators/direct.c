/* C of estimator "direct" (ehservo.estimators.direct.step): docs/c-export.md. The channels unchanged. */
static void UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_channels *c, double u, double *sig,
                      PFX_estimate *e)
{
    (void)p;
    (void)s;
    (void)u;
    (void)sig;
    e->x = c->x;
    e->v = c->v;
    e->a = c->a;
    e->p_L = c->p_L;
    e->d = 0.0;
}
