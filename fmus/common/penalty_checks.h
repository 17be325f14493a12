/* model_check and model_boolean of a penalty FMU (the frames' contract, fmi2_frame.c / fmi3_frame.c), for a model
 * that defines RADIUS and LOAD, the indices of its radius parameter and its wheel-load output in r. */
static int model_check(const double *r, char *message) {
    if (r[RADIUS] <= 0.0) {  /* NaN passes here and is caught by model_step */
        snprintf(message, 256, "parameter radius must be > 0 m, got %g", r[RADIUS]);
        return 1;
    }
    return 0;
}

static int model_boolean(const double *r, size_t index) { return r[LOAD] > 0.0; }  /* in_contact */
