/* C of ehservo/plant/friction.py: LuGre friction (paper eqs. 6-7) or the static Stribeck model. A part of the
   plant models' C (a line-by-line port: the same operations in the same order; exp and tanh are vecmath's, as
   friction.py calls them: vecmath.c comes first). */

/* friction.py: STATIC = FRICTION_MODELS.index("static") (the choice's index in the parameter vector) */
#define PLANT_STATIC @STATIC@

/* friction.stribeck_curve [N]: F_c + (F_s - F_c) exp(-(v/v_s)^2), eq. (7)'s sigma_0 g(v) */
static inline double PLANT_stribeck_curve(double v, double F_c, double F_s, double v_s)
{
    const double r = v / v_s;
    return F_c + (F_s - F_c) * PLANT_exp_nonpos(-(r * r));
}

/* friction.friction: F_f [N] and dz/dt [m/s]; the static model has no state (dz/dt = 0) */
static inline void PLANT_friction(double v, double z, const PLANT_params *p, double *F_f, double *dz)
{
    if (p->friction_model == PLANT_STATIC) {
        /* friction.static_force: tanh(v/v_eps) replaces sgn(v) (a fixed-step integrator cannot take the jump) */
        *F_f = PLANT_tanh(v / p->v_eps) * PLANT_stribeck_curve(v, p->F_c, p->F_s, p->v_s) + p->sigma_2 * v;
        *dz = 0.0;
        return;
    }
    {
        /* friction.lugre_dz, eq. (7): dz/dt = v - |v| z / g(v) */
        const double g = PLANT_stribeck_curve(v, p->F_c, p->F_s, p->v_s) / p->sigma_0;
        const double d = v - fabs(v) * z / g;
        /* friction.lugre_force, eq. (6): F_f = sigma_0 z + sigma_1 dz/dt + sigma_2 v */
        *F_f = p->sigma_0 * z + p->sigma_1 * d + p->sigma_2 * v;
        *dz = d;
    }
}

/* FrictionParams.__post_init__: static friction >= Coulomb friction. 0, or 1 with the message in msg */
static inline int PLANT_check_friction(const PLANT_params *p, char *msg, size_t n)
{
    if (p->F_s < p->F_c) {
        snprintf(msg, n, "plant.F_s: static friction must be >= Coulomb friction F_c = %g N, got %g", p->F_c, p->F_s);
        return 1;
    }
    return 0;
}
