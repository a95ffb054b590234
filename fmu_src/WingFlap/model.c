/* The plant FMU: the section's physics (section.c) behind the FMI layer's
 * hooks.  Co-simulation: exact stepping (lti.c).  Model Exchange: the
 * importer integrates x' = A x + B w with w the inputs it last set (no input
 * derivatives there); nothing switches, so no event indicators and an event
 * update that changes nothing.  Outputs y = C x + D w at the current time,
 * state and inputs in both. */
#define WF_NO_EVENT_INDICATORS
#define WF_NO_EVENT_UPDATE
#include "wf_defaults.h"

#include <string.h>

#include "wf_core.h"

int model_check_custom(int vr, const double *values, wf_env_t *env)
{
    return section_check_custom(vr, values, env);
}

int model_check(const double *values, wf_env_t *env)
{
    return section_check(values, env);
}

int model_prepare(model_t *m, const double *values, wf_env_t *env)
{
    if (section_state_space(values, &m->ss, env) != 0) return -1;
    lti_reset(&m->steps, SEC_NX, PL_NINPUTS);
    return 0;
}

void model_initial_state(const model_t *m, const double *values, double *x)
{
    (void)values;
    memcpy(x, m->ss.x0, sizeof m->ss.x0);
}

int model_do_step(model_t *m, const double *values, const double *wd, double *x,
                  double t, double h, wf_env_t *env)
{
    double w[PL_NINPUTS], xn[SEC_NX];
    const lti_step_t *s = lti_discretize(&m->steps, m->ss.A, m->ss.B, h, env);
    (void)t;
    if (!s) return -1;
    for (int j = 0; j < PL_NINPUTS; j++) w[j] = values[WF_INPUT_VRS[j]];
    lti_advance(s, SEC_NX, PL_NINPUTS, x, w, wd, xn);
    memcpy(x, xn, sizeof xn);
    return 0;
}

double model_get(const model_t *m, const double *values, const double *x, double t, int vr)
{
    const int row = WF_VARIABLES[vr].index;
    const double *Cr = &m->ss.C[row * SEC_NX], *Dr = &m->ss.D[row * PL_NINPUTS];
    double y = 0.0;
    (void)t;
    for (int j = 0; j < SEC_NX; j++) y += Cr[j] * x[j];
    for (int j = 0; j < PL_NINPUTS; j++) y += Dr[j] * values[WF_INPUT_VRS[j]];
    return y;
}

/* x' = A x + B w at the current state and inputs (Model Exchange). */
int model_derivatives(const model_t *m, const double *values, const double *x, double t,
                      double *dx, wf_env_t *env)
{
    double w[PL_NINPUTS];
    (void)t; (void)env;
    for (int j = 0; j < PL_NINPUTS; j++) w[j] = values[WF_INPUT_VRS[j]];
    for (int i = 0; i < SEC_NX; i++) {
        const double *Ai = &m->ss.A[i * SEC_NX], *Bi = &m->ss.B[i * PL_NINPUTS];
        double s = 0.0;
        for (int j = 0; j < SEC_NX; j++) s += Ai[j] * x[j];
        for (int j = 0; j < PL_NINPUTS; j++) s += Bi[j] * w[j];
        dx[i] = s;
    }
    return 0;
}

/* The Jacobian of (x', y) = (A x + B w, C x + D w) applied to the seed: A, B,
 * C, D themselves (linear, time-invariant), exact.  Never called by doStep. */
int model_directional_derivative(const model_t *m, const double *values, const double *x, double t,
                                 const double *sx, const double *sw, double *ddx, double *dy, wf_env_t *env)
{
    (void)values; (void)x; (void)t; (void)env;
    for (int i = 0; i < SEC_NX; i++) {
        const double *Ai = &m->ss.A[i * SEC_NX], *Bi = &m->ss.B[i * PL_NINPUTS];
        double s = 0.0;
        for (int j = 0; j < SEC_NX; j++) s += Ai[j] * sx[j];
        for (int j = 0; j < PL_NINPUTS; j++) s += Bi[j] * sw[j];
        ddx[i] = s;
    }
    for (int i = 0; i < PL_NOUTPUTS; i++) {
        const double *Ci = &m->ss.C[i * SEC_NX], *Di = &m->ss.D[i * PL_NINPUTS];
        double s = 0.0;
        for (int j = 0; j < SEC_NX; j++) s += Ci[j] * sx[j];
        for (int j = 0; j < PL_NINPUTS; j++) s += Di[j] * sw[j];
        dy[i] = s;
    }
    return 0;
}
