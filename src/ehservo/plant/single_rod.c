/* C of the plant model "single-rod" (ehservo/plant/single_rod.py): a differential cylinder with two
   chamber pressures, a 4-way valve per metering edge, cavitation limit, supply relief, LuGre friction and
   end stops.

   ehservo plant parts: vecmath.c valve.c cylinder.c friction.c

   A line-by-line port of the compiled Python (single_rod.py and the parts above): the same IEEE double
   operations in the same order, Python's min/max as ehs_min2/ehs_max2, the same libm calls (exp and tanh:
   vecmath.py's, ported), so an integration step gives the simulation's state bit for bit. Do not "simplify"
   an expression here without the same change in the Python (tests/integration/test_fmu_native.py).

   PLANT_params is SingleRodVector (a choice field as its index; NAME:choice between at signs is that index
   in the generated text, NAME between at signs a number of single_rod.py). State y (SI): x [m], v [m/s],
   p_A [Pa], p_B [Pa] (absolute), z [m], x_v [m], v_v [m/s]. Outputs: x [m], v [m/s], a [m/s^2],
   p_L = p_A - alpha p_B [Pa], p_A [Pa], p_B [Pa], F_f [N]. */

/* single_rod.bulk_modulus [Pa] at chamber pressure pc: 'smooth' cavitation lowers it over dp_cav above p_vap
   (C1 at the top of the band) to BETA_FLOOR_FRACTION beta_e; 'floor' keeps beta_e (the hold is in project) */
static inline double PLANT_bulk_modulus(double pc, const PLANT_params *p)
{
    if (p->cavitation == @CAV_SMOOTH@) {
        const double xi = (pc - p->p_vap) / p->dp_cav;
        if (xi >= 1.0) {
            return p->beta_e;
        }
        if (xi <= 0.0) {
            return p->beta_e * @BETA_FLOOR_FRACTION@;
        }
        return p->beta_e * (@BETA_FLOOR_FRACTION@ + (1.0 - @BETA_FLOOR_FRACTION@) * xi * (2.0 - xi));
    }
    return p->beta_e;
}

/* single_rod.supply_drop [Pa] across a P->chamber edge: with the supply relief, a check valve blocks flow back
   to the pump and the relief holds the line at p_relief */
static inline double PLANT_supply_drop(double pc, const PLANT_params *p)
{
    const double d = p->P_s - pc;
    if (p->relief == @RELIEF_SUPPLY@ && d < 0.0) {
        return ehs_min2(p->p_relief - pc, 0.0);
    }
    return d;
}

/* single_rod.edge_flow [m^3/s] through one metering edge: C_d w o sqrt(2 dp/rho) (regularised root) + C_vl dp,
   the orifice flow of paper eq. (2) per edge */
static inline double PLANT_edge_flow(double opening, double dp, const PLANT_params *p)
{
    return p->C_d * p->w * opening * @SQRT2@ * PLANT_signed_sqrt(dp, p->dp_lam) / sqrt(p->rho) + p->C_vl * dp;
}

/* single_rod.chamber_flows: valve flows into A and B [m^3/s]; P->A and B->T open by x_ul + x_v, P->B and
   A->T by x_ul - x_v, never below 0 */
static void PLANT_chamber_flows(double x_v, double p_A, double p_B, const PLANT_params *p, double *q_a,
                                double *q_b)
{
    const double xo = PLANT_spool_opening(x_v, p);
    const double o_pos = ehs_max2(p->x_ul + xo, 0.0);
    const double o_neg = ehs_max2(p->x_ul - xo, 0.0);
    *q_a = PLANT_edge_flow(o_pos, PLANT_supply_drop(p_A, p), p) - PLANT_edge_flow(o_neg, p_A - p->p_T, p);
    *q_b = PLANT_edge_flow(o_neg, PLANT_supply_drop(p_B, p), p) - PLANT_edge_flow(o_pos, p_B - p->p_T, p);
}

/* single_rod.chamber_volumes [m^3]: dead volume + swept volume at x (mid-stroke for volumes = 'constant'),
   never below MIN_VOLUME_FRACTION of the dead volume */
static inline void PLANT_chamber_volumes(double x, const PLANT_params *p, double *v_a, double *v_b)
{
    const double xs = p->volumes == @VOLUMES_CONSTANT@ ? 0.0 : x;
    const double a = p->V_A0 + p->A * (p->x_stop + xs);
    const double b = p->V_B0 + p->alpha * p->A * (p->x_stop - xs);
    *v_a = ehs_max2(a, @MIN_VOLUME_FRACTION@ * p->V_A0);
    *v_b = ehs_max2(b, @MIN_VOLUME_FRACTION@ * p->V_B0);
}

/* single_rod.chamber_rates: dp_A/dt, dp_B/dt [Pa/s], continuity of each chamber with compressibility and
   cross-port and external leakage (paper eq. 3, per chamber) */
static void PLANT_chamber_rates(double x, double v, double p_A, double p_B, double q_a, double q_b,
                                const PLANT_params *p, double *dpa, double *dpb)
{
    double v_a, v_b;
    double q_i;
    PLANT_chamber_volumes(x, p, &v_a, &v_b);
    q_i = p->C_i * (p_A - p_B);
    *dpa = PLANT_bulk_modulus(p_A, p) / v_a * (q_a - p->A * v - q_i - p->C_eA * (p_A - p->p_atm));
    *dpb = PLANT_bulk_modulus(p_B, p) / v_b * (q_b + p->alpha * p->A * v + q_i - p->C_eB * (p_B - p->p_atm));
}

/* single_rod.force_pressure [Pa]: p_A - alpha p_B - (1 - alpha) p_atm (times A_A: the hydraulic force) */
static inline double PLANT_force_pressure(double p_A, double p_B, const PLANT_params *p)
{
    return p_A - p->alpha * p_B - (1.0 - p->alpha) * p->p_atm;
}

/* single_rod.derivatives: dy/dt for the valve voltage u [V] and the external force F_ext [N]; force balance
   eq. (4) through cylinder.acceleration */
static void PLANT_derivatives(const double *y, double u, double F_ext, const PLANT_params *p, double *dy)
{
    const double x = y[0], v = y[1], p_A = y[2], p_B = y[3], z = y[4], x_v = y[5], v_v = y[6];
    double F_f, dz, dxv, dvv, q_a, q_b, dpa, dpb;
    PLANT_friction(v, z, p, &F_f, &dz);
    PLANT_spool_derivatives(x_v, v_v, u, p, &dxv, &dvv);
    PLANT_chamber_flows(x_v, p_A, p_B, p, &q_a, &q_b);
    PLANT_chamber_rates(x, v, p_A, p_B, q_a, q_b, p, &dpa, &dpb);
    dy[0] = v;
    dy[1] = PLANT_acceleration(x, v, PLANT_force_pressure(p_A, p_B, p), F_f, F_ext, p);
    dy[2] = dpa;
    dy[3] = dpb;
    dy[4] = dz;
    dy[5] = dxv;
    dy[6] = dvv;
}

/* single_rod.output: x, v, a, p_L = p_A - alpha p_B, p_A, p_B, F_f at state y */
static void PLANT_output(const double *y, double F_ext, const PLANT_params *p, double *o)
{
    const double x = y[0], v = y[1], p_A = y[2], p_B = y[3], z = y[4];
    double F_f, dz;
    PLANT_friction(v, z, p, &F_f, &dz);
    o[0] = x;
    o[1] = v;
    o[2] = PLANT_acceleration(x, v, PLANT_force_pressure(p_A, p_B, p), F_f, F_ext, p);
    o[3] = p_A - p->alpha * p_B;
    o[4] = p_A;
    o[5] = p_B;
    o[6] = F_f;
}

/* single_rod.project: chamber pressures >= p_vap (one explicit step may cross it), the spool within its rate
   limit and travel stop (valve.spool_project) */
static void PLANT_project(double *y, const PLANT_params *p)
{
    PLANT_spool_project(&y[5], &y[6], p);
    y[2] = ehs_max2(y[2], p->p_vap);
    y[3] = ehs_max2(y[3], p->p_vap);
}

/* SingleRodParams.vector: with valve_data = 'datasheet' w and omega_v follow from the data sheet
   (effective_valve: the edge flow is Q_N at o = xv_max and dp = dp_N; the -90 deg phase is at 2 pi f_90) */
static void PLANT_derive(PLANT_params *p)
{
    if (p->valve_data == @VALVE_DATA:datasheet@) {
        p->w = p->Q_N / (p->C_d * p->xv_max * sqrt(2.0 * p->dp_N / p->rho));
        p->omega_v = 2.0 * 3.141592653589793 * p->f_90;
    }
}

/* SingleRod.initial_state (rest_pressures): at rest at x0 [m] with p_A0/p_B0, or from the force balance at
   rest with p_A + p_B = P_s + p_T, clipped to [p_T, P_s] */
static void PLANT_initial_state(double x0, const PLANT_params *p, double *y)
{
    const double c = p->k * x0 / p->A + (1.0 - p->alpha) * p->p_atm;
    const double lo = p->p_T, hi = p->P_s;
    double p_a, p_b;
    if (p->p_A0 > 0.0) {
        p_a = p->p_A0;
        p_b = p->p_B0 > 0.0 ? p->p_B0 : ehs_min2(ehs_max2((p->p_A0 - c) / p->alpha, lo), hi);
    } else {
        const double total = p->P_s + p->p_T;
        const double b = (total - c) / (1.0 + p->alpha);
        p_a = ehs_min2(ehs_max2(total - b, lo), hi);
        p_b = ehs_min2(ehs_max2(b, lo), hi);
    }
    y[0] = x0;
    y[1] = 0.0;
    y[2] = p_a;
    y[3] = p_b;
    y[4] = 0.0;
    y[5] = 0.0;
    y[6] = 0.0;
}

/* SingleRod.divergence_limits: a state beyond these means the run blew up */
static void PLANT_divergence_limits(const PLANT_params *p, double *lim)
{
    const double p_max = @DIVERGENCE_MULTIPLE@ * ehs_max2(p->P_s, p->p_relief);
    lim[0] = @STOP_OVERTRAVEL@ * p->x_stop;
    lim[1] = @DIVERGENCE_MULTIPLE@;
    lim[2] = p_max;
    lim[3] = p_max;
    lim[4] = @DIVERGENCE_MULTIPLE@ * ehs_max2(p->F_s, p->F_c) / p->sigma_0;
    lim[5] = @DIVERGENCE_MULTIPLE@ * p->xv_max;
    lim[6] = @DIVERGENCE_MULTIPLE@ * ehs_max2(p->xv_rate_max, p->omega_v * p->xv_max);
}

/* the groups' cross-field checks (their __post_init__); the ranges of each field are generated.
   Returns 0, or 1 with the message in msg. */
static int PLANT_check(const PLANT_params *p, char *msg, size_t n)
{
    if (!(p->p_T < p->P_s)) {
        snprintf(msg, n, "plant.p_T: the tank pressure must be below P_s = %g Pa, got %g", p->P_s, p->p_T);
        return 1;
    }
    if (!(p->p_vap <= p->p_T)) {
        snprintf(msg, n, "plant.p_vap: the cavitation pressure must not exceed p_T = %g Pa, got %g", p->p_T,
                 p->p_vap);
        return 1;
    }
    if (p->relief == @RELIEF_SUPPLY@ && p->p_relief < p->P_s) {
        snprintf(msg, n, "plant.p_relief: the relief setting must be >= P_s = %g Pa, got %g (or set plant.relief "
                 "= 'none')", p->P_s, p->p_relief);
        return 1;
    }
    if (fabs(p->x_design) > p->x_stop) {
        snprintf(msg, n, "plant.x_design: must lie within the stroke +-%g m, got %g", p->x_stop, p->x_design);
        return 1;
    }
    return PLANT_check_friction(p, msg, n);
}
