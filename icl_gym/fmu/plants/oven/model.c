/* A curing oven: a heater element (T_heater) warms the product (T_product); both lose heat to the room.

     C_heater dT_heater/dt  = P_max u - k_hp (T_heater - T_product) - k_ha (T_heater - T_ambient)
     C_product dT_product/dt = k_hp (T_heater - T_product) - k_pa (T_product - T_ambient)

   u (heater command) is saturated to [0, 1]. heater_power = P_max u is an output. Linear, so the exact
   solution for a held u is a matrix exponential (the tests compare against it). */
#include <math.h>
#include <stddef.h>

#include "plant.h"

enum { T_heater, T_product, u, P_max, C_heater, C_product, k_hp, k_ha, k_pa, T_ambient, heater_power, N_VARS };

static const int STATES[] = {T_heater, T_product};
static const double START[N_VARS] = {
    [T_heater] = 20.0, [T_product] = 20.0, [u] = 0.0, [P_max] = 2000.0, [C_heater] = 2000.0,
    [C_product] = 10000.0, [k_hp] = 40.0, [k_ha] = 5.0, [k_pa] = 10.0, [T_ambient] = 20.0, [heater_power] = 0.0,
};

static double saturated(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }

static void derivatives(const double *v, const double *x, double *dx) {
    const double q_hp = v[k_hp] * (x[0] - x[1]);
    dx[0] = (v[P_max] * saturated(v[u]) - q_hp - v[k_ha] * (x[0] - v[T_ambient])) / v[C_heater];
    dx[1] = (q_hp - v[k_pa] * (x[1] - v[T_ambient])) / v[C_product];
}

static void outputs(double *v) { v[heater_power] = v[P_max] * saturated(v[u]); }

static const char *check(const double *v) {
    for (int i = 0; i < N_VARS; i++)
        if (!isfinite(v[i])) return "a variable is not finite";
    if (!(v[C_heater] > 0.0)) return "C_heater must be > 0";
    if (!(v[C_product] > 0.0)) return "C_product must be > 0";
    if (v[k_hp] < 0.0 || v[k_ha] < 0.0 || v[k_pa] < 0.0) return "k_hp, k_ha and k_pa must be >= 0";
    if (v[P_max] < 0.0) return "P_max must be >= 0";
    return NULL;
}

const PlantModel PLANT = {
    .token = "{6f1d2c0e-icl-gym-oven-fmi2-0001}",
    .n_vars = N_VARS,
    .n_states = 2,
    .state_vr = STATES,
    .start = START,
    .time_vr = -1,
    .max_substep = 0.5,
    .derivatives = derivatives,
    .outputs = outputs,
    .check = check,
};
