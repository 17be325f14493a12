/* The penalty law of contact_slaves/penalty.py, operation by operation, on given contact kinematics: a
 * spring-damper on the penetration (predicted prediction_steps steps ahead) that never pulls, and regularised
 * Coulomb friction at the rim point in contact, linearly implicit. Shared by the penalty FMUs, which differ only
 * in how they receive the wheel's state (contact_frame.h: Modelica frame_a scalars or arrays; planar inputs).
 *
 * p: radius, stiffness, damping, mu, v_reg, prediction_steps, rim_mass (the PENALTY_* order). */
#ifndef PENALTY_WRENCH_H
#define PENALTY_WRENCH_H
enum { PENALTY_RADIUS, PENALTY_STIFFNESS, PENALTY_DAMPING, PENALTY_MU, PENALTY_V_REG, PENALTY_PREDICTION,
       PENALTY_RIM_MASS };

/* the normal force of a penetration (m) and its rate (m/s): F_n = max(0, k z + d dz/dt), none without contact */
static double penalty_normal(double sinkage, double rate, double h, const double *p) {
    double penetration = sinkage + p[PENALTY_PREDICTION] * h * rate;
    return penetration <= 0.0 ? 0.0 : fmax(0.0, p[PENALTY_STIFFNESS] * penetration + p[PENALTY_DAMPING] * rate);
}

/* force and torque on the wheel (world) for the kinematics k; returns the normal force, *friction_out the
 * friction's magnitude */
static double penalty_wrench(const ContactKinematics *k, const double *p, double h, double force[3], double torque[3],
                             double *friction_out) {
    double radius = p[PENALTY_RADIUS];
    double normal = penalty_normal(k->sinkage, -k->v_normal, h, p);
    for (int i = 0; i < 3; i++) force[i] = torque[i] = 0.0;
    *friction_out = 0.0;
    if (normal == 0.0) return normal;
    double lever[3], w_x_l[3], v_t[3], friction[3];
    for (int i = 0; i < 3; i++) lever[i] = -(radius - k->sinkage) * k->e_z[i];
    cross3(k->omega, lever, w_x_l);
    double v_point[3] = {k->velocity[0] + w_x_l[0], k->velocity[1] + w_x_l[1], k->velocity[2] + w_x_l[2]};
    double vn = v_point[0] * k->e_z[0] + v_point[1] * k->e_z[1] + v_point[2] * k->e_z[2];
    for (int i = 0; i < 3; i++) v_t[i] = v_point[i] - vn * k->e_z[i];
    double speed2 = v_t[0] * v_t[0] + v_t[1] * v_t[1] + v_t[2] * v_t[2];
    double v_reg = p[PENALTY_V_REG], mu = p[PENALTY_MU];
    double denominator = speed2 + v_reg * v_reg;
    double slope = mu * normal * v_reg * v_reg / (denominator * sqrt(denominator));
    double scale = 1.0 + slope * h / p[PENALTY_RIM_MASS];
    double root = sqrt(speed2 + v_reg * v_reg);
    for (int i = 0; i < 3; i++) friction[i] = -mu * normal * v_t[i] / root / scale;
    for (int i = 0; i < 3; i++) force[i] = normal * k->e_z[i] + friction[i];
    cross3(lever, friction, torque);
    *friction_out = sqrt(friction[0] * friction[0] + friction[1] * friction[1] + friction[2] * friction[2]);
    return normal;
}

#endif
