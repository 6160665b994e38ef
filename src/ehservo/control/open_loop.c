/* C of law "open-loop" (ehservo.control.open_loop.step): docs/c-export.md. The voltage of sample k, the
   last one held beyond the table. */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    const long long n = (long long)(sizeof p->u / sizeof p->u[0]);
    const long long k = (long long)m->k;
    (void)s;
    (void)sig;
    return k < n ? p->u[k] : p->u[n - 1];
}
