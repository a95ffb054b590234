/* Directional derivatives of a model that provides them (wf_derivative.h). */
#include "wf_derivative.h"

#include <math.h>

#if WF_DIRECTIONAL_DERIVATIVES

#define WF_NOUTPUTS_ALLOC (WF_NOUTPUTS > 0 ? WF_NOUTPUTS : 1)

/* "a parameter", "an input", ...: what a message calls a variable */
static const char *causality_name(int c)
{
    switch (c) {
    case WF_PARAMETER: return "a parameter";
    case WF_CALCULATED_PARAMETER: return "a calculated parameter";
    case WF_INPUT: return "an input";
    case WF_OUTPUT: return "an output";
    default: return "a local variable";
    }
}

int wf_directional_derivative(const wf_core_t *k, const model_t *m, int init,
                              const unsigned *unknowns, size_t n_unknowns,
                              const unsigned *knowns, size_t n_knowns,
                              const double *seed, unsigned zero_lo, unsigned zero_hi,
                              double *sensitivity, wf_env_t *env)
{
    double sx[MODEL_NCS_ALLOC] = {0}, sw[WF_NINPUTS_ALLOC] = {0};
    double ddx[MODEL_NCS_ALLOC] = {0}, dy[WF_NOUTPUTS_ALLOC] = {0};
    char buf[40];

    /* every argument first: a refused call computes nothing */
    for (size_t j = 0; j < n_knowns; j++) {
        const wf_variable_t *v;
        if (knowns[j] >= zero_lo && knowns[j] < zero_hi) {
            if (!isfinite(seed[j])) {
                wf_format_real(seed[j], buf, sizeof buf);
                return wf_error(env, "seed[%u] = %s (for value reference %u) is not finite", (unsigned)j, buf,
                                knowns[j]);
            }
            continue;
        }
        if (knowns[j] >= WF_NVARS)
            return wf_error(env, "knowns[%u]: unknown value reference %u", (unsigned)j, knowns[j]);
        v = &WF_VARIABLES[knowns[j]];
        if (v->type != WF_REAL)
            return wf_error(env, "knowns[%u]: %s (value reference %u) is not of type Real", (unsigned)j,
                            v->name, knowns[j]);
        if (!isfinite(seed[j])) {
            wf_format_real(seed[j], buf, sizeof buf);
            return wf_error(env, "seed[%u] = %s (for %s) is not finite", (unsigned)j, buf, v->name);
        }
        if (v->causality == WF_INPUT) {
            sw[v->index] += seed[j];
        } else if (v->state >= 0 && v->state < MODEL_NCS) {
            if (init)
                return wf_error(env, "knowns[%u]: %s is a continuous state, which in Initialization Mode "
                                "is calculated from the parameters (a known only after initialisation)",
                                (unsigned)j, v->name);
            sx[v->state] += seed[j];
        } else {
            return wf_error(env, "knowns[%u]: %s (value reference %u) is %s; the knowns are the inputs%s "
                            "(derivatives with respect to parameters are not provided)", (unsigned)j, v->name,
                            knowns[j], causality_name(v->causality),
                            MODEL_NCS > 0 ? " and the continuous states" : "");
        }
    }
    for (size_t i = 0; i < n_unknowns; i++) {
        const wf_variable_t *v;
        if (unknowns[i] >= WF_NVARS)
            return wf_error(env, "unknowns[%u]: unknown value reference %u", (unsigned)i, unknowns[i]);
        v = &WF_VARIABLES[unknowns[i]];
        if (v->type != WF_REAL)
            return wf_error(env, "unknowns[%u]: %s (value reference %u) is not of type Real", (unsigned)i,
                            v->name, unknowns[i]);
        if (v->causality != WF_OUTPUT && v->causality != WF_CALCULATED_PARAMETER &&
            !(v->derivative >= 0 && v->derivative < MODEL_NCS))
            return wf_error(env, "unknowns[%u]: %s (value reference %u) is %s; the unknowns are the outputs%s",
                            (unsigned)i, v->name, unknowns[i],
                            v->state >= 0 ? "a continuous state" : causality_name(v->causality),
                            MODEL_NCS > 0 ? " and the state derivatives" : "");
    }
    if (n_unknowns == 0) return 0;

    if (model_directional_derivative(m, k->values, k->x, k->time, sx, sw, ddx, dy, env) != 0) return -1;

    for (size_t i = 0; i < n_unknowns; i++) {
        const wf_variable_t *v = &WF_VARIABLES[unknowns[i]];
        double d = v->causality == WF_OUTPUT ? dy[v->index]
                 : v->causality == WF_CALCULATED_PARAMETER ? 0.0 : ddx[v->derivative];
        if (!isfinite(d)) {
            wf_format_real(d, buf, sizeof buf);
            return wf_error(env, "the derivative of %s = %s is not finite (overflow: the seed is too large)",
                            v->name, buf);
        }
    }
    for (size_t i = 0; i < n_unknowns; i++) {
        const wf_variable_t *v = &WF_VARIABLES[unknowns[i]];
        sensitivity[i] = v->causality == WF_OUTPUT ? dy[v->index]
                       : v->causality == WF_CALCULATED_PARAMETER ? 0.0 : ddx[v->derivative];
    }
    return 0;
}

#else
typedef int wf_no_directional_derivatives_t;   /* ISO C: no empty translation unit */
#endif
