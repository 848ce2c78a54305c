/* cobot_controller.c - see cobot_controller.h. Comments name the Python it mirrors. */
#include "cobot_controller.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cobot_plant.h"

#define REPEATED_POLE_TOLERANCE 1e-9

/* -- outer loop ------------------------------------------------------------------------ */

static void format_poles(char *text, size_t size, const double *re, const double *im, int count)
{
    size_t used = 0;
    int k;
    used += (size_t)snprintf(text, size, "[");
    for (k = 0; k < count && used < size; k++) {
        if (im[k] == 0.0) {
            used += (size_t)snprintf(text + used, size - used, "%s%.6g", k ? ", " : "", re[k]);
        } else {
            used += (size_t)snprintf(text + used, size - used, "%s%.6g%+.6gj", k ? ", " : "",
                                     re[k], im[k]);
        }
    }
    if (used < size) {
        snprintf(text + used, size - used, "]");
    }
}

int cobot_check_pole_pair(const double re[2], const double im[2], double out_re[2],
                          double out_im[2], CobotMessage *m)
{
    double bad_re[2], bad_im[2], scale;
    char text[200];
    int k, bad = 0;
    for (k = 0; k < 2; k++) {
        if (!isfinite(re[k]) || !isfinite(im[k])) {
            format_poles(text, sizeof text, re, im, 2);
            return cobot_fail(m, "poles must be finite, got %s", text);
        }
    }
    for (k = 0; k < 2; k++) {
        if (!(re[k] < 0.0)) {
            bad_re[bad] = re[k];
            bad_im[bad++] = im[k];
        }
    }
    if (bad) {
        format_poles(text, sizeof text, bad_re, bad_im, bad);
        return cobot_fail(m, "poles must lie in the open left half-plane (real part < 0, in 1/m) "
                          "for the error to decay along the path; got %s", text);
    }
    scale = 1.0;   /* max(1.0, abs(p[0]), abs(p[1])) */
    if (hypot(re[0], im[0]) > scale) scale = hypot(re[0], im[0]);
    if (hypot(re[1], im[1]) > scale) scale = hypot(re[1], im[1]);
    if (im[0] != 0.0 || im[1] != 0.0) {
        /* abs(p[0] - p[1].conjugate()) */
        if (hypot(re[0] - re[1], im[0] - (-im[1])) > REPEATED_POLE_TOLERANCE * scale
            || im[0] == 0.0) {
            format_poles(text, sizeof text, re, im, 2);
            return cobot_fail(m, "complex poles must come as a conjugate pair sigma +/- i omega, "
                              "got %s", text);
        }
        out_re[0] = out_re[1] = 0.5 * (re[0] + re[1]);
        out_im[0] = fabs(0.5 * (im[0] - im[1]));
        out_im[1] = -out_im[0];
        return 0;
    }
    out_re[0] = re[0] >= re[1] ? re[0] : re[1];   /* sorted(reverse=True) */
    out_re[1] = re[0] >= re[1] ? re[1] : re[0];
    out_im[0] = out_im[1] = 0.0;
    return 0;
}

int cobot_gains_from_poles(const double re[2], const double im[2], double *k_p, double *k_d,
                           CobotMessage *m)
{
    double r[2], i[2];
    if (cobot_check_pole_pair(re, im, r, i, m)) {
        return 1;
    }
    *k_p = r[0] * r[1] - i[0] * i[1];   /* (p1 p2).real */
    *k_d = -(r[0] + r[1]);              /* -(p1 + p2).real */
    return 0;
}

int cobot_check_pole_triple(const double re[3], const double im[3], double out_re[3],
                            double out_im[3], CobotMessage *m)
{
    double bad_re[3], bad_im[3], pair_re[2], pair_im[2];
    char text[240];
    int k, bad = 0, complex_count = 0, real_index = -1;
    for (k = 0; k < 3; k++) {
        if (!isfinite(re[k]) || !isfinite(im[k])) {
            format_poles(text, sizeof text, re, im, 3);
            return cobot_fail(m, "poles must be finite, got %s", text);
        }
    }
    for (k = 0; k < 3; k++) {
        if (!(re[k] < 0.0)) {
            bad_re[bad] = re[k];
            bad_im[bad++] = im[k];
        }
    }
    if (bad) {
        format_poles(text, sizeof text, bad_re, bad_im, bad);
        return cobot_fail(m, "poles must lie in the open left half-plane (real part < 0, in 1/m) "
                          "for the error to decay along the path; got %s", text);
    }
    for (k = 0; k < 3; k++) {
        if (im[k] != 0.0) {
            if (complex_count < 2) {
                pair_re[complex_count] = re[k];
                pair_im[complex_count] = im[k];
            }
            complex_count++;
        } else {
            real_index = k;
        }
    }
    if (complex_count == 0) {   /* sorted(reverse=True) */
        double a = re[0], b = re[1], c = re[2], t;
        if (a < b) { t = a; a = b; b = t; }
        if (b < c) { t = b; b = c; c = t; }
        if (a < b) { t = a; a = b; b = t; }
        out_re[0] = a;
        out_re[1] = b;
        out_re[2] = c;
        out_im[0] = out_im[1] = out_im[2] = 0.0;
        return 0;
    }
    if (complex_count != 2) {
        format_poles(text, sizeof text, re, im, 3);
        return cobot_fail(m, "complex poles must come as a conjugate pair sigma +/- i omega, got %s",
                          text);
    }
    if (cobot_check_pole_pair(pair_re, pair_im, out_re, out_im, m)) {
        return 1;
    }
    out_re[2] = re[real_index];
    out_im[2] = 0.0;
    return 0;
}

int cobot_integral_gains_from_poles(const double re[3], const double im[3], double *k_i,
                                    double *k_p, double *k_d, CobotMessage *m)
{
    double r[3], i[3], pair_re, pair_im, sum_re, sum_im;
    if (cobot_check_pole_triple(re, im, r, i, m)) {
        return 1;
    }
    pair_re = r[0] * r[1] - i[0] * i[1];   /* pair = p1 p2 */
    pair_im = r[0] * i[1] + i[0] * r[1];
    sum_re = r[0] + r[1];                  /* p1 + p2 */
    sum_im = i[0] + i[1];
    *k_i = -(pair_re * r[2] - pair_im * i[2]);                       /* -(pair p3).real */
    *k_p = pair_re + (sum_re * r[2] - sum_im * i[2]);                /* (pair + (p1 + p2) p3).real */
    *k_d = -((r[0] + r[1]) + r[2]);                                  /* -(p1 + p2 + p3).real */
    return 0;
}

int cobot_path_controller_init_integral(CobotPathController *c, CobotPath *path, double k_i,
                                        double k_p, double k_d, double singularity_threshold,
                                        CobotMessage *m)
{
    memset(c, 0, sizeof *c);
    if (!(k_i > 0.0 && k_p > 0.0 && k_d > 0.0 && k_d * k_p > k_i)) {
        return cobot_fail(m, "integral outer-loop gains must be positive with k_d k_p > k_i "
                          "(Hurwitz) for a stable loop, got k_i = %.17g, k_p = %.17g, k_d = %.17g",
                          k_i, k_p, k_d);
    }
    if (!(0.0 < singularity_threshold && singularity_threshold < 1.0)) {
        return cobot_fail(m, "singularity_threshold must lie in (0, 1), got %.17g",
                          singularity_threshold);
    }
    c->path = path;
    c->k_p = k_p;
    c->k_d = k_d;
    c->k_i = k_i;
    c->integral = 1;
    c->singularity_threshold = singularity_threshold;
    return 0;
}

int cobot_path_controller_init(CobotPathController *c, CobotPath *path, double k_p, double k_d,
                               double singularity_threshold, CobotMessage *m)
{
    memset(c, 0, sizeof *c);
    if (!(k_p > 0.0 && k_d > 0.0)) {
        return cobot_fail(m, "outer-loop gains must both be positive for a stable loop, got "
                          "k_p = %.17g, k_d = %.17g", k_p, k_d);
    }
    if (!(0.0 < singularity_threshold && singularity_threshold < 1.0)) {
        return cobot_fail(m, "singularity_threshold must lie in (0, 1), got %.17g",
                          singularity_threshold);
    }
    c->path = path;
    c->k_p = k_p;
    c->k_d = k_d;
    c->singularity_threshold = singularity_threshold;
    return 0;
}

void cobot_linearizing_input(int n, const double *T, const double *T_p, const double *kN_p,
                             double s_p_prime, const double *nu, double singularity_threshold,
                             double *kN, double *s_p_ddot, double *margin, int *limited)
{
    double w[COBOT_MAX_TASK], v[COBOT_MAX_TASK], c_used, Tv;
    const double c = cobot_dot(T, T_p, n);
    const double s2 = s_p_prime * s_p_prime;
    int j;
    *limited = fabs(c) < singularity_threshold;
    c_used = *limited ? copysign(singularity_threshold, c) : c;
    for (j = 0; j < n; j++) {
        w[j] = nu[j] + s2 * kN_p[j];   /* w = nu - b */
    }
    *s_p_ddot = -cobot_dot(T, w, n) / c_used;
    for (j = 0; j < n; j++) {
        v[j] = w[j] + *s_p_ddot * T_p[j];
    }
    Tv = cobot_dot(T, v, n);
    for (j = 0; j < n; j++) {
        kN[j] = v[j] - T[j] * Tv;
    }
    *margin = c;
}

void cobot_controller_command(const CobotPathController *c, int n, const double *R,
                              const double *T, double s_p, double s_p_prime, const double *z,
                              CobotCommand *out)
{
    double nu[COBOT_MAX_TASK];
    int j;
    cobot_path_point(c->path, s_p, out->R_p, out->T_p, out->kN_p);
    for (j = 0; j < n; j++) {
        out->dR[j] = R[j] - out->R_p[j];
        out->dR_prime[j] = T[j] - out->T_p[j] * s_p_prime;
        if (!c->integral || z == NULL) {
            nu[j] = -c->k_p * out->dR[j] - c->k_d * out->dR_prime[j];
        } else {
            nu[j] = -c->k_i * z[j] - c->k_p * out->dR[j] - c->k_d * out->dR_prime[j];
        }
    }
    cobot_linearizing_input(n, T, out->T_p, out->kN_p, s_p_prime, nu, c->singularity_threshold,
                            out->kN, &out->s_p_ddot, &out->margin, &out->limited);
}

void cobot_controller_initial_state(const CobotPathController *c, int n, const double *R,
                                    const double *T, const double *s_p_given,
                                    const double *s_p_prime_given, double *s_p,
                                    double *s_p_prime)
{
    double Rp[COBOT_MAX_TASK], Tp[COBOT_MAX_TASK], kNp[COBOT_MAX_TASK];
    *s_p = s_p_given ? *s_p_given : cobot_path_closest(c->path, R, NULL, NULL);
    if (s_p_prime_given) {
        *s_p_prime = *s_p_prime_given;
    } else {
        cobot_path_point(c->path, *s_p, Rp, Tp, kNp);
        *s_p_prime = cobot_dot(T, Tp, n);
    }
}

/* -- steering controller ------------------------------------------------------------------- */

int cobot_steering_init(CobotSteering *s, const CobotKinematics *kinematics,
                        const CobotPathController *controller, double agreement_gain,
                        double steering_rate_limit, CobotMessage *m)
{
    memset(s, 0, sizeof *s);
    if (!(agreement_gain >= 0.0 && isfinite(agreement_gain))) {
        return cobot_fail(m, "agreement_gain must be finite and >= 0, got %.17g", agreement_gain);
    }
    if (!(steering_rate_limit > 0.0)) {
        return cobot_fail(m, "steering_rate_limit must be > 0 rad/s, got %.17g",
                          steering_rate_limit);
    }
    if (cobot_path_dimension(controller->path) != kinematics->n) {
        return cobot_fail(m, "the path is %d-dimensional but the %s task space has dimension %d",
                          cobot_path_dimension(controller->path), cobot_arch_name, kinematics->n);
    }
    s->kinematics = kinematics;
    s->controller = *controller;
    s->agreement_gain = agreement_gain;
    s->steering_rate_limit = steering_rate_limit;
    return 0;
}

/* cobot_agreement_errors with the angles' tangents and the projections J_i T, |J_i T| of
 * cobot_steering_rates_at given. */
static int agreement_errors_at(const CobotKinematics *k, const CobotAngles *a,
                               const double *projections, double *errors, CobotMessage *m)
{
    const double *phi = a->phi;
    int i;
    for (i = 0; i < COBOT_P(k); i++) {
        double direction[2], t[2], angle;
        direction[0] = projections[3 * i];
        direction[1] = projections[3 * i + 1];
        errors[i] = 0.0;
        if (projections[3 * i + 2] < 1e-12) {   /* hypot(direction) */
            continue;
        }
        if (k->kinds[i] == COBOT_CVT_WHEEL) {   /* cobot_cvt_tangent(k, i, phi[i], t) */
            t[0] = a->raw[2 * i];
            t[1] = a->raw[2 * i + 1];
        } else {
            t[0] = a->raw[2 * i] / a->norm[i];
            t[1] = a->raw[2 * i + 1] / a->norm[i];
        }
        if (t[0] * direction[0] + t[1] * direction[1] < 0.0) {
            direction[0] = -direction[0];
            direction[1] = -direction[1];
        }
        if (k->kinds[i] == COBOT_CVT_WHEEL && isfinite(direction[0]) && isfinite(direction[1])) {
            errors[i] = cobot_wheel_turn(t, direction);   /* no atan2 and angle wrap */
            continue;
        }
        if (cobot_cvt_steering_angle(k, i, direction, phi + i, &angle, m)) {
            return 1;
        }
        errors[i] = angle - phi[i];
    }
    return 0;
}

int cobot_agreement_errors(const CobotSteering *s, const double *R, const double *T,
                           const double *phi, double *errors, CobotMessage *m)
{
    const CobotKinematics *k = s->kinematics;
    double J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK], projections[3 * COBOT_MAX_CVTS];
    const int n = COBOT_N(k);
    CobotAngles a;
    int i;
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    cobot_angles(k, phi, &a);
    for (i = 0; i < COBOT_P(k); i++) {
        const double *Ji = J + 2 * n * i;
        projections[3 * i] = cobot_dot(Ji, T, n);
        projections[3 * i + 1] = cobot_dot(Ji + n, T, n);
        projections[3 * i + 2] = hypot(projections[3 * i], projections[3 * i + 1]);
    }
    return agreement_errors_at(k, &a, projections, errors, m);
}

/* loop.finish_steering_rates on rates[p] in place. The agreement errors come from the
 * angles and projections J_i T of the caller's steering rates when it has them (angles
 * not NULL: cobot_steering_evaluate), else from R, T, phi (cobot_agreement_errors). */
static int finish_rates(const CobotSteering *s, const CobotAngles *angles, const double *projections,
                        const double *R, const double *T, const double *phi, double s_dot,
                        double *rates, int *limited, CobotMessage *m)
{
    const CobotKinematics *k = s->kinematics;
    const int p = COBOT_P(k);
    const double limit = s->steering_rate_limit;
    int i;
    if (k->redundant && s->agreement_gain > 0.0) {
        double errors[COBOT_MAX_CVTS];
        const double gain = s->agreement_gain * fabs(s_dot);
        if (angles != NULL ? agreement_errors_at(k, angles, projections, errors, m)
                           : cobot_agreement_errors(s, R, T, phi, errors, m)) {
            return 1;
        }
        for (i = 0; i < p; i++) {
            rates[i] = rates[i] + gain * errors[i];
        }
    }
    *limited = 0;
    if (limit < INFINITY) {
        for (i = 0; i < p; i++) {
            if (fabs(rates[i]) > limit) {
                *limited = 1;
            }
        }
        if (*limited) {
            for (i = 0; i < p; i++) {   /* numpy.clip */
                const double r = rates[i];
                rates[i] = r < -limit ? -limit : (r > limit ? limit : r);
            }
        }
    }
    return 0;
}

int cobot_finish_steering_rates(const CobotSteering *s, const double *R, const double *T,
                                const double *phi, double s_dot, double *rates, int *limited,
                                CobotMessage *m)
{
    return finish_rates(s, NULL, NULL, R, T, phi, s_dot, rates, limited, m);
}

int cobot_steering_evaluate(const CobotSteering *s, const double *R, const double *phi,
                            double s_dot, double s_p, double s_p_prime,
                            const double *T_reference, CobotSteeringOutput *out, CobotMessage *m)
{
    return cobot_steering_evaluate_integral(s, R, phi, s_dot, s_p, s_p_prime, NULL, T_reference,
                                            out, m);
}

int cobot_steering_evaluate_integral(const CobotSteering *s, const double *R, const double *phi,
                                     double s_dot, double s_p, double s_p_prime, const double *z,
                                     const double *T_reference, CobotSteeringOutput *out,
                                     CobotMessage *m)
{
    const CobotKinematics *k = s->kinematics;
    const int n = COBOT_N(k);
    CobotTangent estimate;
    CobotAngles angles;   /* the tangents at phi and J at R, shared by the three maps below */
    double sensed_T[COBOT_MAX_TASK], sense, J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    double projections[3 * COBOT_MAX_CVTS];
    int j;
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    cobot_angles(k, phi, &angles);
    if (cobot_task_tangent_at(k, J, &angles, T_reference, &estimate, m)) {
        return 1;
    }
    memcpy(out->T, estimate.T, sizeof(double) * n);
    sense = s_dot < 0.0 ? -1.0 : 1.0;
    for (j = 0; j < n; j++) {
        sensed_T[j] = sense * out->T[j];
    }
    cobot_controller_command(&s->controller, n, R, sensed_T, s_p, sense * s_p_prime, z,
                             &out->command);
    cobot_steering_rates_at(k, R, J, &angles, out->T, out->command.kN, s_dot, out->steering_rates,
                            projections);
    if (finish_rates(s, &angles, projections, NULL, NULL, NULL, s_dot, out->steering_rates,
                     &out->rate_limited, m)) {
        return 1;
    }
    out->disagreement = estimate.disagreement;
    out->s_p_rate = s_p_prime * s_dot;
    out->s_p_prime_rate = out->command.s_p_ddot * s_dot;
    /* z' = dR along the travelled s: dz/dt = |s_dot| dR, 0 while limited */
    out->integrating = s->controller.integral && !(out->command.limited || out->rate_limited);
    for (j = 0; j < n; j++) {
        out->integral_rate[j] = out->integrating ? fabs(s_dot) * out->command.dR[j] : 0.0;
    }
    return 0;
}

/* -- co-simulation component --------------------------------------------------------------- */

void cobot_controller_component_init(CobotControllerComponent *c, const CobotSteering *steering,
                                     int path_is_helix, const double *s_p0,
                                     const double *s_p_prime0)
{
    memset(c, 0, sizeof *c);
    c->steering = *steering;
    c->path_is_helix = path_is_helix;
    if (s_p0) {
        c->state.has_s_p = 1;
        c->state.s_p = *s_p0;
    }
    if (s_p_prime0) {
        c->state.has_s_p_prime = 1;
        c->state.s_p_prime = *s_p_prime0;
    }
}

int cobot_controller_component_set_inputs(CobotControllerComponent *c, const double *R,
                                          const double *phi, double s_dot, CobotMessage *m)
{
    const CobotKinematics *k = c->steering.kinematics;
    char text[COBOT_MESSAGE_SIZE / 2];
    int j;
    for (j = 0; j < COBOT_N(k); j++) {
        if (!isfinite(R[j])) {
            cobot_format_vector(text, sizeof text, R, k->n);
            return cobot_fail(m, "controller input R must be finite, got %s", text);
        }
    }
    for (j = 0; j < COBOT_P(k); j++) {
        if (!isfinite(phi[j])) {
            cobot_format_vector(text, sizeof text, phi, k->p);
            return cobot_fail(m, "controller input phi must be finite, got %s", text);
        }
    }
    if (!isfinite(s_dot)) {
        return cobot_fail(m, "controller input operator_speed must be finite, got %g", s_dot);
    }
    memmove(c->state.R, R, sizeof(double) * COBOT_N(k));
    memmove(c->state.phi, phi, sizeof(double) * COBOT_P(k));
    c->state.s_dot = s_dot;
    c->state.has_output = 0;
    c->state.has_prediction = 0;
    return 0;
}

int cobot_controller_component_initialize(CobotControllerComponent *c, CobotMessage *m)
{
    const CobotKinematics *k = c->steering.kinematics;
    CobotControllerState *s = &c->state;
    CobotTangent estimate;
    if (cobot_check_configuration(k, s->R, m)) return 1;
    if (cobot_task_tangent(k, s->R, s->phi, NULL, &estimate, m)) return 1;
    cobot_controller_initial_state(&c->steering.controller, k->n, s->R, estimate.T,
                                   s->has_s_p ? &s->s_p : NULL,
                                   s->has_s_p_prime ? &s->s_p_prime : NULL, &s->s_p,
                                   &s->s_p_prime);
    s->has_s_p = s->has_s_p_prime = 1;
    memcpy(s->T_reference, estimate.T, sizeof(double) * k->n);
    s->has_T_reference = 1;
    s->has_output = 0;
    return 0;
}

int cobot_controller_component_output(CobotControllerComponent *c,
                                      const CobotSteeringOutput **out, CobotMessage *m)
{
    CobotControllerState *s = &c->state;
    if (!s->has_output) {
        if (!s->has_s_p || !s->has_s_p_prime) {
            return cobot_fail(m, "the controller is not initialised");
        }
        if (cobot_check_configuration(c->steering.kinematics, s->R, m)) return 1;
        if (cobot_steering_evaluate_integral(&c->steering, s->R, s->phi, s->s_dot, s->s_p,
                                             s->s_p_prime,
                                             c->steering.controller.integral ? s->z : NULL,
                                             s->has_T_reference ? s->T_reference : NULL,
                                             &s->output, m)) {
            return 1;
        }
        s->has_output = 1;
    }
    *out = &s->output;
    return 0;
}

double cobot_controller_component_path_distance(CobotControllerComponent *c)
{
    CobotControllerState *s = &c->state;
    const double *guess = c->path_is_helix && s->has_closest ? &s->closest_s : NULL;
    double distance = 0.0;
    const double closest = cobot_path_closest(c->steering.controller.path, s->R, guess, &distance);
    s->closest_s = closest;
    s->has_closest = 1;
    return distance;
}

int cobot_controller_component_advance(CobotControllerComponent *c, double h,
                                       const double *applied_rates, CobotMessage *m)
{
    const CobotKinematics *k = c->steering.kinematics;
    CobotControllerState *s = &c->state;
    const CobotSteeringOutput *out;
    double ds, s_p_ddot;
    if (cobot_controller_component_output(c, &out, m)) return 1;
    ds = s->s_dot * h;
    s_p_ddot = out->command.s_p_ddot;
    s->s_p += s->s_p_prime * ds + 0.5 * s_p_ddot * ds * ds;
    s->s_p_prime += s_p_ddot * ds;
    if (out->integrating) {   /* z += ds (dR + ds dR' / 2), ds travelled */
        const double travelled = fabs(ds);
        int j;
        for (j = 0; j < COBOT_N(k); j++) {
            s->z[j] = s->z[j] + travelled * (out->command.dR[j]
                                             + (0.5 * travelled) * out->command.dR_prime[j]);
        }
    }
    memcpy(s->T_reference, out->T, sizeof(double) * COBOT_N(k));
    s->has_T_reference = 1;
    memcpy(s->prediction_R, s->R, sizeof(double) * COBOT_N(k));
    memcpy(s->prediction_phi, s->phi, sizeof(double) * COBOT_P(k));
    memcpy(s->prediction_T, out->T, sizeof(double) * COBOT_N(k));
    memmove(s->prediction_rates, applied_rates ? applied_rates : out->steering_rates,
            sizeof(double) * COBOT_P(k));
    s->prediction_s_dot = s->s_dot;
    s->prediction_h = h;
    s->has_prediction = 1;
    s->has_output = 0;
    return 0;
}

int cobot_controller_component_predict_inputs(CobotControllerComponent *c, CobotMessage *m)
{
    const CobotKinematics *k = c->steering.kinematics;
    CobotControllerState *s = &c->state;
    CobotTangent estimate;
    double R[COBOT_MAX_TASK], phi[COBOT_MAX_CVTS];
    if (!s->has_prediction) {
        return 0;
    }
    if (cobot_integrate_motion(k, s->prediction_R, s->prediction_phi, s->prediction_T,
                               s->prediction_rates, s->prediction_s_dot, s->prediction_h, 1, R,
                               phi, &estimate, m)) {
        return -1;
    }
    memcpy(s->R, R, sizeof(double) * k->n);
    memcpy(s->phi, phi, sizeof(double) * k->p);
    memcpy(s->T_reference, estimate.T, sizeof(double) * k->n);
    s->has_T_reference = 1;
    s->has_prediction = 0;
    s->has_output = 0;
    return 1;
}
