/* LQR: u = clip(-K x, -u_max, u_max) on the paper's vector x[1..10]
 * (wingflap.control.lqr_design + clipped_command; u_max = 0: unbounded, as
 * control.limit).  K is designed here from the plant's parameters (the plant
 * block at WF_PLANT_BLOCK) and the weights: the CARE on the 8 aeroelastic
 * states (design.c), at initialisation and whenever a parameter changes (the
 * glue calls model_prepare again).  No state: the law is memoryless.
 *
 * Model Exchange: a feedthrough, u evaluated at the inputs the importer set.
 * The clip is continuous; its kinks at K x = -+u_max are event indicators
 * (u_max - s, u_max + s, s = K x) so that an importer can restart its
 * integration there; the event changes nothing (no discrete state). */
#define WF_NO_STATE
#define WF_NO_DERIVATIVES   /* Model Exchange: no continuous state, no discrete one */
#define WF_NO_EVENT_UPDATE
#include "wf_defaults.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "design.h"
#include "wf_core.h"

#if VR_x_10 != VR_x_1 + 9 || IN_x_10 != IN_x_1 + 9 || CP_K_1 != 0 || CP_K_10 != 9
#error "x[1..10] must be consecutive inputs and K[1..10] the calculated parameters in order"
#endif

int model_check_custom(int vr, const double *v, wf_env_t *env)
{
    return ds_check_custom(vr, v, env);
}

int model_check(const double *v, wf_env_t *env)
{
    return ds_check(v, env);
}

int model_prepare(model_t *m, const double *v, wf_env_t *env)
{
    ds_problem_t pr;
    ds_result_t res;
    char vs[40];
    if (ds_problem(v + WF_PLANT_BLOCK, v[VR_q_disp], v[VR_q_vel], v[VR_q_lag], v[VR_r_u], &pr, env) != 0 ||
        ds_riccati(&pr, &res, env) != 0)
        return ds_failed("LQR", v, env);
    memcpy(m->K10, res.K10, sizeof m->K10);
    m->lim = v[VR_u_max] == 0 ? HUGE_VAL : v[VR_u_max];
    if (!env->event) return 0;               /* no event log: skip the formatting */
    wf_format_real(pr.V, vs, sizeof vs);
    wf_event(env, "LQR design at V = %s m/s: %d sign iterations, %d Newton-Kleinman corrections, "
             "relative Riccati residual %.3g", vs, res.sign_iterations, res.newton_iterations, res.residual);
    return 0;
}

double model_get(const model_t *m, const double *v, const double *x, double t, int vr)
{
    double s;
    (void)x; (void)t;
    if (vr != VR_u) return m->K10[WF_VARIABLES[vr].index];   /* K[1..10] */
    s = ds_switching(m->K10, &v[VR_x_1]);
    if (!isfinite(s)) return s;          /* overflow: the glue refuses it, never clipped away */
    s = -s;
    if (s > m->lim) s = m->lim;
    if (s < -m->lim) s = -m->lim;
    return s + 0.0;                      /* + 0.0: no -0.0 */
}

/* ------------------------------------------------------- model exchange */

void model_event_indicators(const model_t *m, const double *v, const double *x, double t, double *z)
{
    double s;
    (void)x; (void)t;
    if (!isfinite(m->lim)) {                 /* unbounded: no kink */
        z[0] = z[1] = 1.0;
        return;
    }
    s = ds_switching(m->K10, &v[VR_x_1]);
    z[0] = m->lim - s;
    z[1] = m->lim + s;
}

/* ------------------------------------------------ directional derivative */

/* u = clip(-K x): du = -K dx inside the band |K x| <= u_max (and always when
 * unbounded), 0 where the clip holds u at -+u_max (|K x| > u_max).  Exact
 * wherever u is differentiable; on a kink (|K x| = u_max exactly) it is the
 * band's one-sided derivative, the limit from inside (documented in
 * docs/layer/directional_derivatives.md). */
int model_directional_derivative(const model_t *m, const double *v, const double *x, double t,
                                 const double *sx, const double *sw, double *ddx, double *dy, wf_env_t *env)
{
    double s = ds_switching(m->K10, &v[VR_x_1]);
    char ss[40];
    (void)x; (void)t; (void)sx; (void)ddx;
    if (!isfinite(s)) {
        wf_format_real(s, ss, sizeof ss);
        return wf_error(env, "K x = %s is not finite (overflow: the inputs are too large)", ss);
    }
    dy[OUT_u] = fabs(s) > m->lim ? 0.0 : -ds_switching(m->K10, &sw[IN_x_1]);
    return 0;
}
