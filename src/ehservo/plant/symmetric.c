/* C of the plant model "symmetric" (ehservo/plant/symmetric.py): the paper's double-ended cylinder
   driven by a servo-proportional valve, with LuGre friction and end stops.

   ehservo plant parts: vecmath.c valve.c cylinder.c friction.c

   A line-by-line port of the compiled Python (symmetric.py and the parts above, each the C of the
   module of its name): the same IEEE double operations in the same order, Python's min/max as
   ehs_min2/ehs_max2 (the first argument unless the second compares greater/less, as numba evaluates
   them), the same libm calls (sqrt, copysign, fabs, floor; exp and tanh are vecmath.py's, ported),
   so an integration step gives the simulation's state bit for bit. Do not "simplify" an expression
   here without the same change in the Python: the order of the operations is the contract
   (tests/integration/test_fmu_native.py).

   Assembled by ehservo.export.fmu_native: PLANT_params is the plant's compiled parameter vector
   (SymmetricVector, one double per field, a choice field as its index), PLANT_ the generated
   prefix, a NAME between at signs a number of symmetric.py. State y (SI): x [m], v [m/s],
   p_L [Pa], z [m], x_v [m], v_v [m/s]. Outputs: x [m], v [m/s], a [m/s^2], p_L [Pa], F_f [N]. */

/* cylinder.pressure_rate (the symmetric plant's; single-rod has a continuity per chamber): dP_L/dt [Pa/s],
   continuity with compressibility and leakage, eq. (3): Q_L = A v + C_tp P_L + V_t/(4 beta_e) dP_L/dt */
static inline double PLANT_pressure_rate(double Q_L, double v, double P_L, const PLANT_params *p)
{
    return 4.0 * p->beta_e / p->V_t * (Q_L - p->A * v - p->C_tp * P_L);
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

/* symmetric.project: hold the spool state within its rate limit and travel stop after each integration step
   (valve.spool_project) */
static void PLANT_project(double *y, const PLANT_params *p)
{
    PLANT_spool_project(&y[4], &y[5], p);
}

/* the parameters as the equations use them (SymmetricParams.vector: as given) */
static void PLANT_derive(PLANT_params *p)
{
    (void)p;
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

/* the groups' cross-field checks (their __post_init__); the ranges of each field are generated.
   Returns 0, or 1 with the message in msg. */
static int PLANT_check(const PLANT_params *p, char *msg, size_t n)
{
    return PLANT_check_friction(p, msg, n);
}
