/* The penalty contact with Modelica MultiBody frame_a inputs (contact_frame.h's layout: 0-23 frame_a and
 * contact-plane inputs, 24-31 parameters, 32-41 outputs), for the FMI 2.0 (scalar) and FMI 3.0 (array) FMUs
 * that include it after defining MODEL_IDENTIFIER, their token and N_REALS >= 42. */
#ifndef PENALTY_MODEL_H
#define PENALTY_MODEL_H
#include <math.h>
#include <stdio.h>
#include "contact_frame.h"
#include "penalty_wrench.h"

#define PENALTY_START_VALUES \
    0, 0, 0.125,  1, 0, 0, 0, 1, 0, 0, 0, 1,  0, 0, 0,  0, 0, 0,  0, 0, 0,  0, 0, 1, \
    0.125, 2.0e5, 500.0, 0.6, 0.02, 1.0, 0.6666666666666666, 1e-3, \
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0

/* r[RADIUS .. RIM_MASS] in penalty_wrench.h's order */
enum { RADIUS = 24, STIFFNESS, DAMPING, MU, V_REG, PREDICTION, RIM_MASS, EPS,
       F = 32, T_OUT = 35, SINKAGE = 38, LOAD, SLIP, FRICTION };

static int model_step(double *r, double h, char *message) {
    ContactKinematics k;
    double force[3], torque[3];
    contact_kinematics(r, r[RADIUS], &k);
    r[SINKAGE] = fmax(k.sinkage, 0.0);
    r[SLIP] = slip_ratio(k.spin, r[RADIUS], k.v_forward, r[EPS]);
    r[LOAD] = penalty_wrench(&k, r + RADIUS, h, force, torque, &r[FRICTION]);
    to_cut_in_frame_a(r + 3, force, torque, r + F, r + T_OUT);
    if (!isfinite(r[LOAD]) || !isfinite(r[SLIP])) {
        snprintf(message, 256, "non-finite contact force (sinkage %g m)", k.sinkage);
        return 1;
    }
    return 0;
}

#include "penalty_checks.h"

#endif
