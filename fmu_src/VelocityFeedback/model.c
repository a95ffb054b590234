/* VelocityFeedback: u = -(g_h h_dot + g_alpha alpha_dot)  (N.m/m), the law of
 * wingflap.control.velocity_feedback.  Positive gains damp the bending-torsion
 * flutter mode near V_F (docs/controllers.md).  Memoryless: no state, no design.
 * Model Exchange: a linear feedthrough, no state, no event. */
#define WF_NO_CUSTOM_CHECKS
#define WF_NO_DESIGN
#define WF_NO_STATE
#define WF_FEEDTHROUGH      /* Model Exchange: no continuous state, no event */
#include "wf_defaults.h"

double model_get(const model_t *m, const double *v, const double *x, double t, int vr)
{
    (void)m; (void)x; (void)t; (void)vr;    /* the one output: u */
    /* + 0.0: no -0.0, as the Python law */
    return -(v[VR_g_h] * v[VR_h_dot] + v[VR_g_alpha] * v[VR_alpha_dot]) + 0.0;
}

/* du = -(g_h dh_dot + g_alpha dalpha_dot): the law is linear in its inputs, so
 * this is its Jacobian, exact; no state. */
int model_directional_derivative(const model_t *m, const double *v, const double *x, double t,
                                 const double *sx, const double *sw, double *ddx, double *dy, wf_env_t *env)
{
    (void)m; (void)x; (void)t; (void)sx; (void)ddx; (void)env;
    dy[OUT_u] = -(v[VR_g_h] * sw[IN_h_dot] + v[VR_g_alpha] * sw[IN_alpha_dot]);
    return 0;
}
