/* What the FMI layer needs from a model: the hooks every fmu_src/<Model>/model.c
 * implements.  No FMI here: the glue (fmi2_glue.c) owns instances, the state
 * machine, time and I/O; wf_core.c holds what is the same for every model.
 *
 * Values are one array indexed by value reference (the generated variables.h),
 * parameters and inputs included; x is the model's state (MODEL_NX entries,
 * continuous states and any discrete mode the model keeps there).  A hook that
 * fails writes its message with wf_error(env, ...) and returns -1. */
#ifndef WINGFLAP_FMU_MODEL_H
#define WINGFLAP_FMU_MODEL_H

#include <stddef.h>

#include "wf_env.h"
#include "variables.h"   /* generated from the model's declaration */
#include "model.h"       /* the model's: MODEL_NX, model_t (its design) */

#include "wf_visibility.h"
WF_HIDDEN_BEGIN

#define MODEL_NX_ALLOC (MODEL_NX > 0 ? MODEL_NX : 1)
#define WF_NINPUTS_ALLOC (WF_NINPUTS > 0 ? WF_NINPUTS : 1)

/* A parameter whose declared check is "custom" (called in declaration order,
 * among the declared checks). */
int model_check_custom(int vr, const double *values, wf_env_t *env);

/* Checks across parameters, after every per-variable check passed. */
int model_check(const double *values, wf_env_t *env);

/* The model's design for checked parameters (state space, gains, ...). */
int model_prepare(model_t *m, const double *values, wf_env_t *env);

/* The state at the start time. */
void model_initial_state(const model_t *m, const double *values, double *x);

/* Advance x from t to t + h; inputs values[WF_INPUT_VRS[j]] at t with
 * derivatives wd[j] (first-order hold; zero when not given). */
int model_do_step(model_t *m, const double *values, const double *wd, double *x,
                  double t, double h, wf_env_t *env);

/* An output or calculated parameter (value reference vr) at time t. */
double model_get(const model_t *m, const double *values, const double *x, double t, int vr);

/* ------------------------------------------- Model Exchange (FMI 2.0 and 3.0)
 * A model that provides Model Exchange (its declaration: [model]
 * model_exchange = true) defines in model.h
 *   MODEL_NCS  its continuous states, x[0 .. MODEL_NCS) (<= MODEL_NX; the rest
 *              of x is discrete state, changed only at events)
 *   MODEL_NZ   its event indicators
 * and implements the three hooks below.  The importer integrates x[0..NCS);
 * inputs (values) are what it last set.  A model without Model Exchange
 * includes wf_defaults.h with WF_NO_MODEL_EXCHANGE. */
#ifndef MODEL_NCS
#define MODEL_NCS 0
#endif
#ifndef MODEL_NZ
#define MODEL_NZ 0
#endif
#define MODEL_NCS_ALLOC (MODEL_NCS > 0 ? MODEL_NCS : 1)
#define MODEL_NZ_ALLOC (MODEL_NZ > 0 ? MODEL_NZ : 1)

/* What an event iteration step reports (FMI 2.0's fmi2EventInfo, 3.0's
 * fmi3UpdateDiscreteStates outputs). */
typedef struct {
    int again;                  /* another iteration is needed (discrete state still changing) */
    int states_changed;         /* the continuous states were re-initialised */
    int terminate;              /* the model asks to end the simulation */
    int next_time_defined;      /* a time event lies ahead, at next_time */
    double next_time;
} wf_event_info_t;

/* dx/dt of the continuous states at time t. */
int model_derivatives(const model_t *m, const double *values, const double *x, double t,
                      double *dx, wf_env_t *env);

/* The event indicators z[0 .. MODEL_NZ) at time t: an event is where one changes sign. */
void model_event_indicators(const model_t *m, const double *values, const double *x, double t, double *z);

/* One event iteration at time t (after initialisation, at a state, time or
 * step event): update the discrete state (and continuous states that jump)
 * in x; report in *info. */
int model_event_update(model_t *m, const double *values, double *x, double t,
                       wf_event_info_t *info, wf_env_t *env);

/* ------------------------------------------ directional derivatives (both FMI versions)
 * A model whose declaration says [model] directional_derivatives = true
 * (variables.h: WF_DIRECTIONAL_DERIVATIVES 1; the modelDescription then says
 * providesDirectionalDerivative = true) implements this hook; for any other
 * model the glue never calls it and fmi2/fmi3GetDirectionalDerivative refuse.
 * The model's equations at the current point are x' = f(t, x, w) (Model
 * Exchange states x[0 .. MODEL_NCS)) and y = g(t, x, w); with a seed sx on the
 * continuous states (MODEL_NCS entries; zero in Initialization Mode) and sw on
 * the inputs (WF_NINPUTS entries, by input position), write
 *   ddx = df/dx sx + df/dw sw   (MODEL_NCS entries)
 *   dy  = dg/dx sx + dg/dw sw   (WF_NOUTPUTS entries, by output position),
 * in SI units per unit of seed.  Provide it only where it is exact (the
 * Jacobian itself, not a difference quotient) and cheap: the glue checks the
 * value references, the seeds and that the result is finite (wf_derivative.c). */
#ifndef WF_DIRECTIONAL_DERIVATIVES
#define WF_DIRECTIONAL_DERIVATIVES 0   /* a variables.h from before the key */
#endif
int model_directional_derivative(const model_t *m, const double *values, const double *x, double t,
                                 const double *sx, const double *sw, double *ddx, double *dy, wf_env_t *env);

WF_HIDDEN_END

#endif
