/* Actuator: the flap servo between a controller's command u_c and the
 * plant's hinge moment u: u'' = omega_n^2 (u_c - u) - 2 zeta omega_n u' with
 * |u| <= u_max and |u'| <= u_dot_max (0: no limit), u_c with first-order
 * hold.  The dynamics are servo.c's; here the FMI layer's hooks.  Outputs u
 * and u_dot are states (no feedthrough).  Python reference:
 * wingflap/actuator.py; semantics: docs/models/Actuator.md.
 *
 * Model Exchange (docs/layer/model_exchange.md): the importer integrates
 * (u, u_dot) with the derivatives of the current mode; the mode changes only
 * in the event update, by the rules of the co-simulation step (servo.c) at
 * one instant: reaching a limit (position before rate), leaving a limited
 * mode (rate: the free acceleration turns inward; position: the command is
 * back inside).  Event indicators, per mode (1 where unused):
 *   free       U(1+e) - u, U(1+e) + u, R(1+e) - u_dot, R(1+e) + u_dot
 *   rate sg    sg a_free(u, sg R, u_c), U(1+e) - sg u
 *   position   sg u_c - U(1-e)
 * with e = SERVO_EVENT_RTOL, as in co-simulation: a crossing within roundoff
 * of a limit the state stands on (just after leaving it) is not an event,
 * and an indicator is never exactly 0 there. */
#include "fmu_model.h"

#include <math.h>
#include <stdlib.h>

int model_check_custom(int vr, const double *values, wf_env_t *env)
{
    (void)values;
    return wf_error(env, "parameter %s has check = \"custom\" but the Actuator has no custom check",
                    WF_VARIABLES[vr].name);
}

/* The declared checks make every parameter finite and omega_n, zeta > 0;
 * the dynamics also need omega_n^2 and 2 zeta omega_n finite. */
int model_check(const double *v, wf_env_t *env)
{
    const double wn = v[VR_omega_n], zeta = v[VR_zeta];
    char a[40], b[40];
    const int wn2_bad = !isfinite(wn * wn);
    if (!wn2_bad && isfinite(2.0 * zeta * wn) && isfinite(zeta * zeta)) return 0;
    wf_format_real(wn, a, sizeof a);      /* formatted for a refusal only */
    if (wn2_bad)
        return wf_error(env, "omega_n = %s rad/s is too large (omega_n^2 overflows)", a);
    wf_format_real(zeta, b, sizeof b);
    return wf_error(env, "zeta = %s with omega_n = %s rad/s is too large (2 zeta omega_n or zeta^2 overflows)",
                    b, a);
}

int model_prepare(model_t *m, const double *v, wf_env_t *env)
{
    (void)env;
    servo_init(&m->servo, v[VR_omega_n], v[VR_zeta], v[VR_u_max], v[VR_u_dot_max]);
    return 0;
}

/* At rest at zero, free (inside any limit). */
void model_initial_state(const model_t *m, const double *values, double *x)
{
    (void)m; (void)values;
    x[0] = 0.0;
    x[1] = 0.0;
    x[2] = SERVO_FREE;
}

int model_do_step(model_t *m, const double *values, const double *wd, double *x,
                  double t, double h, wf_env_t *env)
{
    (void)t;
    return servo_step(&m->servo, x, values[VR_u_c], wd[IN_u_c], h, env);
}

double model_get(const model_t *m, const double *values, const double *x, double t, int vr)
{
    (void)m; (void)values; (void)t;
    return vr == VR_u ? x[0] : x[1];
}

/* ------------------------------------------------------- model exchange */

/* A limit counts as reached when the importer stopped within ME_REACH_RTOL
 * of it (relative to the limit) with the motion heading outward, or beyond
 * it: an importer locates an indicator's zero to its own tolerance, on
 * either side. */
#define ME_REACH_RTOL 1e-10

static double a_free(const servo_t *s, double u, double v, double uc)
{
    return s->wn2 * (uc - u) - 2.0 * s->alpha * v;
}

int model_derivatives(const model_t *m, const double *values, const double *x, double t,
                      double *dx, wf_env_t *env)
{
    const servo_t *s = &m->servo;
    int mode;
    (void)t;
    if (servo_mode_of(s, x[2], &mode) != 0) return wf_error(env, "invalid actuator mode %.17g in the state", x[2]);
    if (mode == SERVO_FREE) {
        dx[0] = x[1];
        dx[1] = a_free(s, x[0], x[1], values[VR_u_c]);
    } else if (abs(mode) == 1) {
        dx[0] = mode > 0 ? s->R : -s->R;      /* = x[1], set on entering the mode */
        dx[1] = 0.0;
    } else {
        dx[0] = dx[1] = 0.0;
    }
    return 0;
}

void model_event_indicators(const model_t *m, const double *values, const double *x, double t, double *z)
{
    const servo_t *s = &m->servo;
    const double e = SERVO_EVENT_RTOL, u = x[0], v = x[1], uc = values[VR_u_c];
    int mode = SERVO_FREE;
    (void)t;
    z[0] = z[1] = z[2] = z[3] = 1.0;
    if (servo_mode_of(s, x[2], &mode) != 0) mode = SERVO_FREE;  /* refused by the derivatives and the update */
    if (mode == SERVO_FREE) {
        if (isfinite(s->U)) {
            z[0] = (s->U + e * s->U) - u;
            z[1] = (s->U + e * s->U) + u;
        }
        if (isfinite(s->R)) {
            z[2] = (s->R + e * s->R) - v;
            z[3] = (s->R + e * s->R) + v;
        }
    } else if (abs(mode) == 1) {
        const double sg = mode > 0 ? 1.0 : -1.0;
        z[0] = sg * a_free(s, u, sg * s->R, uc);
        if (isfinite(s->U)) z[1] = (s->U + e * s->U) - sg * u;
    } else {                  /* the update leaves when sg u_c < U: zero at U (1 - e) */
        z[0] = ((mode > 0 ? uc : -uc) + e * s->U) - s->U;
    }
}

/* Reached the limit of f = sg y - L (y = u or u_dot) heading outward (dir > 0)? */
static int reached(double f, double L, double dir)
{
    return f > 0 || (f > -ME_REACH_RTOL * L && dir > 0);
}

int model_event_update(model_t *m, const double *values, double *x, double t,
                       wf_event_info_t *info, wf_env_t *env)
{
    const servo_t *s = &m->servo;
    const double uc = values[VR_u_c], U = s->U, R = s->R;
    double u = x[0], v = x[1];
    int mode, changed = 0, n;
    if (servo_mode_of(s, x[2], &mode) != 0) return wf_error(env, "invalid actuator mode %.17g in the state", x[2]);
    for (n = 0; n <= SERVO_MAX_EVENTS; n++) {
        int next = mode;
        if (mode == SERVO_FREE) {
            const double a = a_free(s, u, v, uc);
            if (isfinite(U) && reached(u - U, U, v)) next = SERVO_POS_UP;
            else if (isfinite(U) && reached(-u - U, U, -v)) next = SERVO_POS_DN;
            else if (isfinite(R) && reached(v - R, R, a)) next = SERVO_RATE_UP;
            else if (isfinite(R) && reached(-v - R, R, -a)) next = SERVO_RATE_DN;
            if (abs(next) == 2) {
                u = next > 0 ? U : -U;          /* the rate is stopped on the limit */
                v = 0.0;
            } else if (next != SERVO_FREE) {
                v = next > 0 ? R : -R;
                if (isfinite(U)) u = u > U ? U : u < -U ? -U : u;
            }
        } else if (abs(mode) == 1) {
            const double sg = mode > 0 ? 1.0 : -1.0;
            if (isfinite(U) && reached(sg * u - U, U, 1.0)) {
                next = 2 * mode;
                u = sg * U;
                v = 0.0;
            } else if (sg * a_free(s, u, sg * R, uc) <= 0) {
                next = SERVO_FREE;              /* the rate stays sg R: continuous */
            }
        } else {
            if ((mode > 0 ? uc : -uc) - U < 0) next = SERVO_FREE;    /* u = +-U, u_dot = 0 stay */
        }
        if (next == mode) break;
        wf_event(env, "t = %.17g s: %s -> %s (u = %.17g, u_dot = %.17g)", t, servo_mode_name(mode), servo_mode_name(next),
                 u, v);
        mode = next;
        changed = 1;
    }
    if (n > SERVO_MAX_EVENTS)
        return wf_error(env, "more than %d actuator mode changes at t = %.17g s (chattering)", SERVO_MAX_EVENTS, t);
    x[0] = u;
    x[1] = v;
    x[2] = mode;
    /* A mode change switches the derivatives: reported as changed states, so
     * that an importer restarts its integrator (fmusim, for one, resets CVODE
     * only then) even where u and u_dot did not jump. */
    info->again = 0;
    info->states_changed = changed;
    info->terminate = 0;
    info->next_time_defined = 0;
    return 0;
}

/* ------------------------------------------------ directional derivative */

/* The Jacobian of the mode the last event update left (the mode is discrete
 * state, constant between events): free, x' = (u_dot, wn^2 (u_c - u) -
 * 2 zeta wn u_dot), linear; rate- or position-limited, x' constant (0).
 * Outputs u, u_dot are the states.  Exact within the mode. */
int model_directional_derivative(const model_t *m, const double *values, const double *x, double t,
                                 const double *sx, const double *sw, double *ddx, double *dy, wf_env_t *env)
{
    const servo_t *s = &m->servo;
    int mode;
    (void)values; (void)t;
    if (servo_mode_of(s, x[2], &mode) != 0) return wf_error(env, "invalid actuator mode %.17g in the state", x[2]);
    if (mode == SERVO_FREE) {
        ddx[0] = sx[1];
        ddx[1] = s->wn2 * (sw[IN_u_c] - sx[0]) - 2.0 * s->alpha * sx[1];
    } else {
        ddx[0] = ddx[1] = 0.0;
    }
    dy[OUT_u] = sx[0];
    dy[OUT_u_dot] = sx[1];
    return 0;
}
