/* A planar penalty contact as an FMI 2.0 co-simulation FMU: the wheel moves in the world x-z plane (axle along y)
 * over flat ground at height ground_z; inputs x, z, pitch and their rates, outputs the force (Fx, Fz) and the
 * torque about the axle (My) on the wheel. The law is common/penalty_wrench.h on the planar kinematics (the 3D
 * ones with y, roll and yaw zero), so on a planar rover it matches contact_slaves/penalty.py.
 * Value references: 0-5 inputs, 6-14 parameters, 15-21 outputs; Boolean 0: in_contact. */
#define MODEL_IDENTIFIER "planar_penalty"
#define MODEL_GUID "{3b7e2c94-51d8-4a6f-8e0b-9c2f7d4a1e65}"
#define N_REALS 22
#define N_BOOLEANS 1

#include <math.h>
#include <stdio.h>
#include "../../common/contact_frame.h"
#include "../../common/penalty_wrench.h"

static const double START[N_REALS] = {
    0, 0.125, 0, 0, 0, 0,
    0.125, 2.0e5, 500.0, 0.6, 0.02, 1.0, 0.6666666666666666, 1e-3, 0.0,
    0, 0, 0, 0, 0, 0, 0};

enum { X, Z, PITCH, VX, VZ, PITCH_RATE, RADIUS, EPS = 13, GROUND_Z, FX, FZ, MY, SINKAGE, LOAD, SLIP, FRICTION };

static int model_step(double *r, double h, char *message) {
    /* the ground's normal is z, the axle y: e_z = (0, 0, 1), e_x = axle x e_z = (1, 0, 0) */
    ContactKinematics k = {{r[X], 0.0, r[Z]}, {0.0, 1.0, 0.0}, {r[VX], 0.0, r[VZ]}, {0.0, r[PITCH_RATE], 0.0},
                           r[RADIUS] - (r[Z] - r[GROUND_Z]), {1.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, r[VX], r[VZ], 0.0,
                           r[PITCH_RATE]};
    double force[3], torque[3];
    r[SINKAGE] = fmax(k.sinkage, 0.0);
    r[SLIP] = slip_ratio(k.spin, r[RADIUS], k.v_forward, r[EPS]);
    r[LOAD] = penalty_wrench(&k, r + RADIUS, h, force, torque, &r[FRICTION]);
    r[FX] = force[0];
    r[FZ] = force[2];
    r[MY] = torque[1];
    if (!isfinite(r[LOAD]) || !isfinite(r[SLIP])) {
        snprintf(message, 256, "non-finite contact force (sinkage %g m)", k.sinkage);
        return 1;
    }
    return 0;
}

#include "../../common/penalty_checks.h"

#include "../../common/fmi2_frame.c"
