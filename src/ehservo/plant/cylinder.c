/* C of ehservo/plant/cylinder.py: force balance with the spring load (paper eq. 4) and the end stops, as every
   plant model uses them. A part of the plant models' C (a line-by-line port: the same operations in the same
   order). cylinder.pressure_rate, the continuity (3) of the symmetric plant's one load pressure (V_t, C_tp), is in
   symmetric.c. */

/* cylinder.end_stop_force [N]: a stiff spring-damper past +-x_stop that only pushes (the damping is cut where
   it would make the force pull the piston into the stop) */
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

/* cylinder.acceleration [m/s^2]: force balance, eq. (4): P_L A = m a + k x + F_f + F_ext (+ end stops) */
static inline double PLANT_acceleration(double x, double v, double P_L, double F_f, double F_ext,
                                        const PLANT_params *p)
{
    return (P_L * p->A - p->k * x - F_f - F_ext - PLANT_end_stop_force(x, v, p)) / p->m;
}
