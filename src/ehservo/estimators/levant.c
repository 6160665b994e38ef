/* C of estimator "levant" (ehservo.estimators.levant.step): docs/c-export.md. s->state: z_0..z_n, then the
   started flag at n+1; p->taylor is the (n+1)x(n+1) table row-major. pow() is libm's, as numba's '**'. */
/* ehservo check: p->n >= 1.0 && p->n <= 5.0 ; levant.order is 1..5 */
static void UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_channels *c, double u, double *sig,
                      PFX_estimate *e)
{
    double *z = s->state;
    const int n = (int)p->n;
    const int started = n + 1;
    double z0;
    double z1;
    double z2;
    (void)u;
    if (z[started] == 0.0) { /* at rest at the first measurement */
        z[0] = c->x;
        for (int i = 1; i < n + 1; ++i) {
            z[i] = 0.0;
        }
    }
    /* the state is the estimate at t_k; the update below, with this sample's error, transports it to t_k+1 */
    z0 = z[0];
    z1 = z[1];
    z2 = n >= 2 ? z[2] : (double)NAN;
    if (z[started] != 0.0) {
        const double err = z[0] - c->x;
        const double sg = err > 0.0 ? 1.0 : (err < 0.0 ? -1.0 : 0.0);
        const double ae = fabs(err);
        for (int i = 0; i < n + 1; ++i) { /* ascending i: z_j (j > i) are still the old values */
            double acc = z[i] - p->Ts * p->gain[i] * (p->power[i] > 0.0 ? pow(ae, p->power[i]) : 1.0) * sg;
            for (int j = i + 1; j < n + 1; ++j) {
                acc += p->taylor[i * (n + 1) + j] * z[j];
            }
            z[i] = acc;
        }
    }
    z[started] = 1.0;
    sig[0] = z0;
    e->x = p->estimated_position != 0.0 ? z0 : c->x;
    e->v = z1;
    e->a = z2;
    e->p_L = c->p_L;
    e->d = 0.0;
}
