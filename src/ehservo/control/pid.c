/* C of law "pid" (ehservo.control.pid.step): docs/c-export.md. s->state: I, D, e_prev. */
/* ehservo check: p->Tf + p->Ts > 0.0 ; pid.Tf + pid.Ts > 0 */
static double UNIT_step(const UNIT_params *p, UNIT_state *s, const PFX_meas *m, double *sig)
{
    const double e = -m->e1; /* PID convention: error = reference - measurement */
    const double I = s->state[0];
    const double u_p = p->Kp * e;
    const double D_new = p->Tf / (p->Tf + p->Ts) * s->state[1] + p->Kd / (p->Tf + p->Ts) * (e - s->state[2]);
    double I_try = I + p->Ki * p->Ts * e;
    const double u_try = p->Kff * m->v_d + u_p + I_try + D_new;
    double u;
    /* clamping anti-windup: hold the integral while it would push further into saturation */
    if ((u_try > p->u_limit && e > 0.0) || (u_try < -p->u_limit && e < 0.0)) {
        I_try = I;
    }
    u = p->Kff * m->v_d + u_p + I_try + D_new;
    s->state[0] = I_try;
    s->state[1] = D_new;
    s->state[2] = e;
    sig[0] = u_p;
    sig[1] = I_try;
    sig[2] = D_new;
    return u;
}
