/* Penalty wheel-ground contact as an FMI 2.0 co-simulation FMU: the model of contact_slaves/penalty.py.
 * Value references: see modelDescription.xml (0-23 inputs, 24-31 parameters, 32-41 outputs;
 * Boolean 0: in_contact). */
#define MODEL_IDENTIFIER "penalty_contact"
#define MODEL_GUID "{8c4e810f-3df3-4a00-8b4b-7a1f3a3e1c01}"
#define N_REALS 42
#define N_BOOLEANS 1  /* in_contact */

static const double START[N_REALS] = {
    0, 0, 0.125,  1, 0, 0, 0, 1, 0, 0, 0, 1,  0, 0, 0,  0, 0, 0,  0, 0, 0,  0, 0, 1,
    0.125, 2.0e5, 500.0, 0.6, 0.02, 1.0, 0.6666666666666666, 1e-3,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0};

#include <math.h>
#include <stdio.h>
#include "../../common/contact_frame.h"

enum { RADIUS = 24, STIFFNESS, DAMPING, MU, V_REG, PREDICTION, RIM_MASS, EPS,
       F = 32, T_OUT = 35, SINKAGE = 38, LOAD, SLIP, FRICTION };

static int model_step(double *r, double h, char *message) {
    ContactKinematics k;
    contact_kinematics(r, r[RADIUS], &k);
    double radius = r[RADIUS];
    double rate = -k.v_normal;
    double penetration = k.sinkage + r[PREDICTION] * h * rate;
    double normal = penetration <= 0.0 ? 0.0 : fmax(0.0, r[STIFFNESS] * penetration + r[DAMPING] * rate);
    double force[3] = {0, 0, 0}, torque[3] = {0, 0, 0}, friction_magnitude = 0.0;
    r[SINKAGE] = fmax(k.sinkage, 0.0);
    r[SLIP] = slip_ratio(k.spin, radius, k.v_forward, r[EPS]);
    if (normal != 0.0) {
        double lever[3], w_x_l[3], v_t[3], friction[3];
        for (int i = 0; i < 3; i++) lever[i] = -(radius - k.sinkage) * k.e_z[i];
        cross3(k.omega, lever, w_x_l);
        double v_point[3] = {k.velocity[0] + w_x_l[0], k.velocity[1] + w_x_l[1], k.velocity[2] + w_x_l[2]};
        double vn = v_point[0] * k.e_z[0] + v_point[1] * k.e_z[1] + v_point[2] * k.e_z[2];
        for (int i = 0; i < 3; i++) v_t[i] = v_point[i] - vn * k.e_z[i];
        double speed2 = v_t[0] * v_t[0] + v_t[1] * v_t[1] + v_t[2] * v_t[2];
        double v_reg = r[V_REG], mu = r[MU];
        double denominator = speed2 + v_reg * v_reg;
        double slope = mu * normal * v_reg * v_reg / (denominator * sqrt(denominator));
        double scale = 1.0 + slope * h / r[RIM_MASS];
        double root = sqrt(speed2 + v_reg * v_reg);
        for (int i = 0; i < 3; i++) friction[i] = -mu * normal * v_t[i] / root / scale;
        for (int i = 0; i < 3; i++) force[i] = normal * k.e_z[i] + friction[i];
        cross3(lever, friction, torque);
        friction_magnitude = sqrt(friction[0] * friction[0] + friction[1] * friction[1] + friction[2] * friction[2]);
    }
    r[LOAD] = normal;
    r[FRICTION] = friction_magnitude;
    to_cut_in_frame_a(r + 3, force, torque, r + F, r + T_OUT);
    if (!isfinite(normal) || !isfinite(r[SLIP])) {
        snprintf(message, 256, "non-finite contact force (sinkage %g m)", k.sinkage);
        return 1;
    }
    return 0;
}

static int model_check(const double *r, char *message) {
    if (r[RADIUS] <= 0.0) {  /* NaN passes here and is caught by model_step */
        snprintf(message, 256, "parameter radius must be > 0 m, got %g", r[RADIUS]);
        return 1;
    }
    return 0;
}

static int model_boolean(const double *r, size_t index) { return r[LOAD] > 0.0; }

#include "../../common/fmi2_frame.c"
