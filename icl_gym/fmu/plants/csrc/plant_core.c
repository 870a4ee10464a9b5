/* Fixed-step RK4 over a plant's continuous states: shared by the FMI 2.0 and FMI 3.0 wrappers. */
#include <math.h>
#include <string.h>

#include "plant.h"

void plant_reset(PlantState *s) {
    memset(s, 0, sizeof(*s));
    memcpy(s->v, PLANT.start, sizeof(double) * (size_t)PLANT.n_vars);
    PLANT.outputs(s->v);
}

void plant_set_time(PlantState *s, double t) {
    s->time = t;
    if (PLANT.time_vr >= 0) s->v[PLANT.time_vr] = t;
}

static void with_states(const double *v, const double *x, double *tmp) {
    memcpy(tmp, v, sizeof(double) * (size_t)PLANT.n_vars);
    for (int i = 0; i < PLANT.n_states; i++) tmp[PLANT.state_vr[i]] = x[i];
}

const char *plant_do_step(PlantState *s, double h) {
    const char *why = PLANT.check(s->v);
    if (why) return why;
    if (!(h > 0.0) || !isfinite(h)) return "communication step size must be a finite number > 0";
    const int n = PLANT.n_states;
    int substeps = (int)ceil(h / PLANT.max_substep - 1e-9);
    if (substeps < 1) substeps = 1;
    const double dt = h / substeps;
    double x[PLANT_MAX_STATES], k1[PLANT_MAX_STATES], k2[PLANT_MAX_STATES], k3[PLANT_MAX_STATES],
        k4[PLANT_MAX_STATES], y[PLANT_MAX_STATES], tmp[PLANT_MAX_VARS];
    for (int i = 0; i < n; i++) x[i] = s->v[PLANT.state_vr[i]];
    for (int k = 0; k < substeps; k++) {
        with_states(s->v, x, tmp);
        PLANT.derivatives(tmp, x, k1);
        for (int i = 0; i < n; i++) y[i] = x[i] + 0.5 * dt * k1[i];
        PLANT.derivatives(tmp, y, k2);
        for (int i = 0; i < n; i++) y[i] = x[i] + 0.5 * dt * k2[i];
        PLANT.derivatives(tmp, y, k3);
        for (int i = 0; i < n; i++) y[i] = x[i] + dt * k3[i];
        PLANT.derivatives(tmp, y, k4);
        for (int i = 0; i < n; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return "the state became non-finite";
    for (int i = 0; i < n; i++) s->v[PLANT.state_vr[i]] = x[i];
    plant_set_time(s, s->time + h);
    PLANT.outputs(s->v);
    return NULL;
}
