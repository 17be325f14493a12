/* The penalty contact of penalty_contact as an FMI 3.0 co-simulation FMU that keeps its vectors and its 3x3 matrix as
 * Float64 arrays (FMI 3.0 serialises them row-major): value references 0-5 the arrays frame_a.r_0[3],
 * frame_a.R.T[3,3], v_0[3], frame_a.R.w[3], terrain.point[3], terrain.normal[3]; 6-13 the scalar parameters;
 * 14-15 the arrays frame_a.f[3], frame_a.t[3]; 16-19 the scalar outputs; 20 time; Boolean 21 in_contact. The reals
 * are laid out as penalty_contact's (common/penalty_model.h), time last. */
#define MODEL_IDENTIFIER "penalty_arrays"
#define MODEL_TOKEN "{6d1f0b7a-3c2e-4f8a-9b51-0e7c4a2d9f13}"
#define N_REALS 43
#define N_FLOATS 21
#define N_BOOLEANS 1

#include "../../common/penalty_model.h"

static const double START[N_REALS] = {PENALTY_START_VALUES, 0};
static const size_t FLOAT_OFFSETS[N_FLOATS + 1] = {0, 3, 12, 15, 18, 21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 35, 38,
                                                   39, 40, 41, 42, 43};

#include "../../common/fmi3_frame.c"
