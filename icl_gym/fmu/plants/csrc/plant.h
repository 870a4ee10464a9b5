/* The interface between icl-gym's plant models (one model.c per plant) and the FMI wrappers (fmi2_cs.c,
   fmi3_cs.c). Every variable of a plant is a Float64 whose value reference is its index in `v`. */
#ifndef ICL_PLANT_H
#define ICL_PLANT_H

#define PLANT_MAX_VARS 32
#define PLANT_MAX_STATES 8

typedef struct {
    const char *token;          /* the GUID (FMI 2) / instantiationToken (FMI 3) of modelDescription.xml */
    int n_vars;                 /* value references 0 .. n_vars - 1 */
    int n_states;
    const int *state_vr;        /* value references of the continuous states */
    const double *start;        /* start value of every variable */
    int time_vr;                /* value reference of the independent variable (time), or -1 */
    double max_substep;         /* the RK4 substep bound inside one communication step (s) */
    /* d(states)/dt from all variables `v` (parameters and inputs) and the states `x` */
    void (*derivatives)(const double *v, const double *x, double *dxdt);
    /* recompute the calculated outputs in `v` from its states, inputs and parameters */
    void (*outputs)(double *v);
    /* NULL when the parameters and inputs are valid, else a message naming the variable */
    const char *(*check)(const double *v);
} PlantModel;

extern const PlantModel PLANT;

typedef struct {
    double v[PLANT_MAX_VARS];
    double time;
} PlantState;

void plant_reset(PlantState *s);
void plant_set_time(PlantState *s, double t);
/* advance by h seconds; NULL on success, else why not (the state is then unchanged) */
const char *plant_do_step(PlantState *s, double h);

#endif
