/* C of estimator "pressure" (ehservo.estimators.pressure.step): docs/c-export.md.
   a = (A p_L - k x)/m, eq. (4) with F = 0. */
/* ehservo check: p->m > 0.0 ; design m > 0 */
static void UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_channels *c, double u, double *sig,
                      PFX_estimate *e)
{
    (void)s;
    (void)u;
    (void)sig;
    e->x = c->x;
    e->v = c->v;
    e->a = (p->A * c->p_L - p->k * c->x) / p->m;
    e->p_L = c->p_L;
    e->d = 0.0;
}
