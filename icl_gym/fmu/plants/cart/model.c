/* A cart on a rail: position x, velocity v, a motor force F_max u (u saturated to [-1, 1]) and viscous
   friction b v:

     dx/dt = v,    m dv/dt = F_max u - b v

   speed = |v| is an output. For a held u the exact solution is v(t) = v_inf + (v0 - v_inf) exp(-b t / m),
   v_inf = F_max u / b (the tests compare against it). */
#include <math.h>
#include <stddef.h>

#include "plant.h"

enum { x, v, u, mass, F_max, friction, speed, time, N_VARS };

static const int STATES[] = {x, v};
static const double START[N_VARS] = {
    [x] = 0.0, [v] = 0.0, [u] = 0.0, [mass] = 1.0, [F_max] = 2.0, [friction] = 0.5, [speed] = 0.0, [time] = 0.0,
};

static double saturated(double a) { return a < -1.0 ? -1.0 : (a > 1.0 ? 1.0 : a); }

static void derivatives(const double *var, const double *s, double *ds) {
    ds[0] = s[1];
    ds[1] = (var[F_max] * saturated(var[u]) - var[friction] * s[1]) / var[mass];
}

static void outputs(double *var) { var[speed] = fabs(var[v]); }

static const char *check(const double *var) {
    for (int i = 0; i < N_VARS; i++)
        if (!isfinite(var[i])) return "a variable is not finite";
    if (!(var[mass] > 0.0)) return "mass must be > 0";
    if (var[friction] < 0.0) return "friction must be >= 0";
    if (var[F_max] < 0.0) return "F_max must be >= 0";
    return NULL;
}

const PlantModel PLANT = {
    .token = "{b2a7e9d4-icl-gym-cart-fmi3-0001}",
    .n_vars = N_VARS,
    .n_states = 2,
    .state_vr = STATES,
    .start = START,
    .time_vr = time,
    .max_substep = 0.01,
    .derivatives = derivatives,
    .outputs = outputs,
    .check = check,
};
