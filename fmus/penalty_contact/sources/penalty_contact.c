/* Penalty wheel-ground contact as an FMI 2.0 co-simulation FMU: the model of contact_slaves/penalty.py
 * (common/penalty_model.h). Value references: see modelDescription.xml (0-23 inputs, 24-31 parameters,
 * 32-41 outputs; Boolean 0: in_contact). */
#define MODEL_IDENTIFIER "penalty_contact"
#define MODEL_GUID "{8c4e810f-3df3-4a00-8b4b-7a1f3a3e1c01}"
#define N_REALS 42
#define N_BOOLEANS 1  /* in_contact */

#include "../../common/penalty_model.h"

static const double START[N_REALS] = {PENALTY_START_VALUES};

#include "../../common/fmi2_frame.c"
