/* A frictionless penalty contact as an FMI 2.0 co-simulation FMU: the normal spring-damper of common/penalty_wrench.h
 * along the contact plane's normal, from the wheel centre's position and velocity and the plane (world) alone; no
 * rotation, no angular velocity in, the force on the wheel (world) out, no torque (without friction there is none
 * about the centre). On a wheel whose axle lies in the plane it matches contact_slaves/penalty.py with
 * friction_coefficient 0. Value references: 0-11 inputs, 12-15 parameters, 16-20 outputs; Boolean 0: in_contact. */
#define MODEL_IDENTIFIER "normal_penalty"
#define MODEL_GUID "{9a4c6e21-7f3b-4d58-b2e0-1c8d5f9a3b76}"
#define N_REALS 21
#define N_BOOLEANS 1

#include <math.h>
#include <stdio.h>
#include "../../common/contact_frame.h"
#include "../../common/penalty_wrench.h"

static const double START[N_REALS] = {0, 0, 0.125, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0.125, 2.0e5, 500.0, 1.0,
                                      0, 0, 0, 0, 0};

enum { POSITION, VELOCITY = 3, POINT = 6, NORMAL = 9, RADIUS = 12, STIFFNESS, DAMPING, PREDICTION, F = 16, SINKAGE = 19,
       LOAD };

static int model_step(double *r, double h, char *message) {
    const double *c = r + POSITION, *v = r + VELOCITY, *p = r + POINT, *n = r + NORMAL;
    double length = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    double height_of_centre = (c[0] - p[0]) * n[0] + (c[1] - p[1]) * n[1] + (c[2] - p[2]) * n[2];
    double sinkage = r[RADIUS] * length - height_of_centre, e_z[3];
    for (int i = 0; i < 3; i++) e_z[i] = n[i] / length;
    double v_normal = v[0] * e_z[0] + v[1] * e_z[1] + v[2] * e_z[2];
    /* penalty_wrench.h's parameter order from the radius on: no friction is used */
    const double law[] = {r[RADIUS], r[STIFFNESS], r[DAMPING], 0.0, 1.0, r[PREDICTION], 1.0};
    double normal = penalty_normal(sinkage, -v_normal, h, law);
    for (int i = 0; i < 3; i++) r[F + i] = normal * e_z[i];
    r[SINKAGE] = fmax(sinkage, 0.0);
    r[LOAD] = normal;
    if (!isfinite(normal)) {
        snprintf(message, 256, "non-finite contact force (sinkage %g m)", sinkage);
        return 1;
    }
    return 0;
}

#include "../../common/penalty_checks.h"

#include "../../common/fmi2_frame.c"
