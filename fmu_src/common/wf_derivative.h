/* Directional derivatives, the same for FMI 2.0 and 3.0: the request's value
 * references and seeds checked and turned into the model's hook
 * (fmu_model.h: model_directional_derivative), its result picked per unknown.
 * docs/layer/directional_derivatives.md. */
#ifndef WINGFLAP_WF_DERIVATIVE_H
#define WINGFLAP_WF_DERIVATIVE_H

#include <stddef.h>

#include "wf_core.h"

#include "wf_visibility.h"
WF_HIDDEN_BEGIN

/* sensitivity[i] = sum_j d unknowns[i] / d knowns[j] * seed[j] at the core's
 * time, state and inputs, for a designed model m.  Knowns: Real inputs, and
 * (not in Initialization Mode, init = 1, where the states are calculated
 * from the parameters) the continuous states; unknowns: outputs, state
 * derivatives, and calculated parameters (functions of the parameters only:
 * 0).  Knowns with value references in [zero_lo, zero_hi) are inputs the
 * equations do not depend on (FMI 3.0's input derivatives der(u), read only by
 * co-simulation steps): their seed changes nothing.  Other value references
 * >= WF_NVARS are refused.  On a -1 the message is in env and sensitivity is
 * unchanged.  Only for a model with WF_DIRECTIONAL_DERIVATIVES. */
int wf_directional_derivative(const wf_core_t *k, const model_t *m, int init,
                              const unsigned *unknowns, size_t n_unknowns,
                              const unsigned *knowns, size_t n_knowns,
                              const double *seed, unsigned zero_lo, unsigned zero_hi,
                              double *sensitivity, wf_env_t *env);

WF_HIDDEN_END

#endif
