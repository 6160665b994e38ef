/* C of the plant model "symmetric" (ehservo/plant/symmetric.py): the paper's double-ended cylinder
   driven by a servo-proportional valve, with LuGre friction and end stops.

   A line-by-line port of the compiled Python (valve.py, cylinder.py, friction.py, symmetric.py):
   the same IEEE double operations in the same order, Python's min/max as ehs_min2/ehs_max2 (the
   first argument unless the second compares greater/less, as numba evaluates them), the same libm
   calls (sqrt, exp, tanh, copysign, fabs), so an integration step gives the simulation's state bit
   for bit. Do not "simplify" an expression here without the same change in the Python: the order
   of the operations is the contract.

   Assembled by ehservo.export.fmu_native: PLANT_params is the plant's compiled parameter vector
   (SymmetricVector, one double per field, a choice field as its index), PLANT_ the generated
   prefix. State y (SI): x [m], v [m/s], p_L [Pa], z [m], x_v [m], v_v [m/s]. Outputs: x [m],
   v [m/s], a [m/s^2], p_L [Pa], F_f [N]. */

/* friction.py: STATIC = FRICTION_MODELS.index("static") */
#define PLANT_STATIC @STATIC@

/* valve.saturate: clip u to [-limit, limit] */
static inline double PLANT_saturate(double u, double limit)
{
    return ehs_min2(ehs_max2(u, -limit), limit);
}

/* valve.spool_derivatives: eq. (1) in the time domain, with the rate limit (the velocity state stops
   growing at the limit; PLANT_project holds it there after each step). */
static inline void PLANT_spool_derivatives(double x_v, double v_v, double u, const PLANT_params *p,
                                           double *dxv, double *dvv)
{
    const double x_cmd = p->k_v * PLANT_saturate(u, p->u_max);
    double acc = p->omega_v * p->omega_v * (x_cmd - x_v) - 2.0 * p->xi_v * p->omega_v * v_v;
    if ((v_v >= p->xv_rate_max && acc > 0.0) || (v_v <= -p->xv_rate_max && acc < 0.0)) {
        acc = 0.0;
    }
    *dxv = PLANT_saturate(v_v, p->xv_rate_max);
    *dvv = acc;
}

/* valve.signed_sqrt: sgn(dp) sqrt|dp|, linear below dp_lam (bounds the stiffness of (2) near P_L = +-P_s) */
static inline double PLANT_signed_sqrt(double dp, double dp_lam)
{
    const double a = fabs(dp);
    if (a >= dp_lam) {
        return copysign(sqrt(a), dp);
    }
    return dp / sqrt(dp_lam);
}

/* valve.load_flow: Q_L [m^3/s], eq. (2), the port opening limited to the travel +-xv_max */
static inline double PLANT_load_flow(double x_v, double P_L, const PLANT_params *p)
{
    const double xo = PLANT_saturate(x_v, p->xv_max);
    const double s = xo > 0.0 ? 1.0 : (xo < 0.0 ? -1.0 : 0.0);
    return p->C_d * p->w * xo * PLANT_signed_sqrt(p->P_s - s * P_L, p->dp_lam) / sqrt(p->rho);
}

/* cylinder.pressure_rate: dP_L/dt [Pa/s], continuity with compressibility and leakage, eq. (3) */
static inline double PLANT_pressure_rate(double Q_L, double v, double P_L, const PLANT_params *p)
{
    return 4.0 * p->beta_e / p->V_t * (Q_L - p->A * v - p->C_tp * P_L);
}

/* cylinder.end_stop_force [N]: a stiff spring-damper past +-x_stop that only pushes */
static inline double PLANT_end_stop_force(double x, double v, const PLANT_params *p)
{
    if (x > p->x_stop) {
        return ehs_max2(p->k_stop * (x - p->x_stop) + p->c_stop * v, 0.0);
    }
    if (x < -p->x_stop) {
        return ehs_min2(p->k_stop * (x + p->x_stop) + p->c_stop * v, 0.0);
    }
    return 0.0;
}

/* cylinder.acceleration [m/s^2]: force balance with the spring load, eq. (4) */
static inline double PLANT_acceleration(double x, double v, double P_L, double F_f, double F_ext,
                                        const PLANT_params *p)
{
    return (P_L * p->A - p->k * x - F_f - F_ext - PLANT_end_stop_force(x, v, p)) / p->m;
}

/* friction.stribeck_curve [N]: F_c + (F_s - F_c) exp(-(v/v_s)^2) */
static inline double PLANT_stribeck_curve(double v, double F_c, double F_s, double v_s)
{
    const double r = v / v_s;
    return F_c + (F_s - F_c) * exp(-(r * r));
}

/* friction.friction: F_f [N] and dz/dt [m/s]; LuGre (eqs. 6-7) or the static model (z frozen) */
static inline void PLANT_friction(double v, double z, const PLANT_params *p, double *F_f, double *dz)
{
    if (p->friction_model == PLANT_STATIC) {
        *F_f = tanh(v / p->v_eps) * PLANT_stribeck_curve(v, p->F_c, p->F_s, p->v_s) + p->sigma_2 * v;
        *dz = 0.0;
        return;
    }
    {
        /* friction.lugre_dz, eq. (7): dz/dt = v - |v| z / g(v) */
        const double g = PLANT_stribeck_curve(v, p->F_c, p->F_s, p->v_s) / p->sigma_0;
        const double d = v - fabs(v) * z / g;
        /* friction.lugre_force, eq. (6) */
        *F_f = p->sigma_0 * z + p->sigma_1 * d + p->sigma_2 * v;
        *dz = d;
    }
}

/* symmetric.derivatives: dy/dt for the valve voltage u [V] (saturated inside) and the external force F_ext [N] */
static void PLANT_derivatives(const double *y, double u, double F_ext, const PLANT_params *p, double *dy)
{
    const double x = y[0], v = y[1], P_L = y[2], z = y[3], x_v = y[4], v_v = y[5];
    double F_f, dz, dxv, dvv;
    PLANT_friction(v, z, p, &F_f, &dz);
    PLANT_spool_derivatives(x_v, v_v, u, p, &dxv, &dvv);
    dy[0] = v;
    dy[1] = PLANT_acceleration(x, v, P_L, F_f, F_ext, p);
    dy[2] = PLANT_pressure_rate(PLANT_load_flow(x_v, P_L, p), v, P_L, p);
    dy[3] = dz;
    dy[4] = dxv;
    dy[5] = dvv;
}

/* symmetric.output: x, v, a, p_L, F_f at state y (none depends on u) */
static void PLANT_output(const double *y, double F_ext, const PLANT_params *p, double *o)
{
    const double x = y[0], v = y[1], P_L = y[2], z = y[3];
    double F_f, dz;
    PLANT_friction(v, z, p, &F_f, &dz);
    o[0] = x;
    o[1] = v;
    o[2] = PLANT_acceleration(x, v, P_L, F_f, F_ext, p);
    o[3] = P_L;
    o[4] = F_f;
}

/* symmetric.project: hold the spool velocity state at the rate limit after each integration step */
static void PLANT_project(double *y, const PLANT_params *p)
{
    y[5] = ehs_min2(ehs_max2(y[5], -p->xv_rate_max), p->xv_rate_max);
}

/* PlantModel.initial_state: at rest at x0 [m] */
static void PLANT_initial_state(double x0, const PLANT_params *p, double *y)
{
    (void)p;
    y[0] = x0;
    y[1] = 0.0;
    y[2] = 0.0;
    y[3] = 0.0;
    y[4] = 0.0;
    y[5] = 0.0;
}

/* Symmetric.divergence_limits: a state beyond these means the run blew up (end stops passed twice over,
   or @DIVERGENCE_MULTIPLE@ times a physical range) */
static void PLANT_divergence_limits(const PLANT_params *p, double *lim)
{
    lim[0] = @STOP_OVERTRAVEL@ * p->x_stop;
    lim[1] = @DIVERGENCE_MULTIPLE@;
    lim[2] = @DIVERGENCE_MULTIPLE@ * p->P_s;
    lim[3] = @DIVERGENCE_MULTIPLE@ * ehs_max2(p->F_s, p->F_c) / p->sigma_0;
    lim[4] = @DIVERGENCE_MULTIPLE@ * p->xv_max;
    lim[5] = @DIVERGENCE_MULTIPLE@ * ehs_max2(p->xv_rate_max, p->omega_v * p->xv_max);
}

/* the groups' cross-field checks (FrictionParams.__post_init__); the ranges of each field are generated.
   Returns 0, or 1 with the message in msg. */
static int PLANT_check(const PLANT_params *p, char *msg, size_t n)
{
    if (p->F_s < p->F_c) {
        snprintf(msg, n, "plant.F_s: static friction must be >= Coulomb friction F_c = %g N, got %g", p->F_c,
                 p->F_s);
        return 1;
    }
    return 0;
}
