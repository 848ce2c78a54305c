/* cobot_plant.c - see cobot_plant.h. Comments name the Python it mirrors. */
#include "cobot_plant.h"

#include <math.h>
#include <string.h>

/* core/loop.py MAX_TURN_PER_SUBSTEP, MAX_TRAVEL_PER_SUBSTEP, MAX_SUBSTEPS */
#define MAX_TURN_PER_SUBSTEP 0.01
#define MAX_TRAVEL_PER_SUBSTEP 0.01
#define MAX_SUBSTEPS 10000

/* core/loop.py substeps_for: the Runge-Kutta substeps of a step; 0 (and *m) if refused. */
static int substeps_for(double h, const double *rates, int p, double s_dot, int least, CobotMessage *m)
{
    double fastest = 0.0, needed;
    int i;
    if (!(h > 0.0 && isfinite(h))) {
        cobot_fail(m, "the step h must be a positive finite time in s, got %g", h);
        return 0;
    }
    for (i = 0; i < p; i++) fastest = fmax(fastest, fabs(rates[i]));
    needed = fmax(fmax(fastest * h / MAX_TURN_PER_SUBSTEP, fabs(s_dot) * h / MAX_TRAVEL_PER_SUBSTEP),
                  (double)least);
    if (!(needed <= MAX_SUBSTEPS)) {
        cobot_fail(m, "operator_speed = %g %s/s and steering rates up to %g rad/s over a step of %g s "
                   "need %.3g Runge-Kutta substeps, more than %d; expected a step of at most %.3g s "
                   "or slower inputs", s_dot, cobot_arch_length_unit, fastest, h, needed, MAX_SUBSTEPS,
                   h * MAX_SUBSTEPS / needed);
        return 0;
    }
    needed = ceil(needed - 1e-9); /* as core/loop.py: the last bit of h does not count */
    return needed > 1.0 ? (int)needed : 1;
}

/* core/loop.py _parabola_minimum: least value of the parabola through (0, a), (1/2, m), (1, b). */
static double parabola_minimum(double a, double m, double b)
{
    const double curvature = 2.0 * (a + b - 2.0 * m), slope = b - a;
    if (!(curvature > 0.0)) return fmin(fmin(a, m), b);
    return m - slope * slope / (4.0 * curvature);
}

/* core/loop.py _check_chord: 1 (and *m) if the chord from a to b reaches the domain's edge. */
static int chord_reaches_edge(const CobotKinematics *k, const double *a, const double *b, CobotMessage *m)
{
    double at_a[64], at_b[64], mid[64], point[COBOT_MAX_TASK] = {0.0}, ma[64], mb[64];
    const int n = k->n, count = cobot_arch_domain_count;
    int i, j, iteration;
    if (count > 64) return 0;
#define AT(lam, out)                                                                  \
    do {                                                                              \
        for (j = 0; j < n; j++) point[j] = a[j] + (lam) * (b[j] - a[j]);              \
        cobot_arch_domain_margins(point, k->parameters, out);                        \
    } while (0)
    AT(0.0, at_a);
    AT(1.0, at_b);
    AT(0.5, mid);
    for (i = 0; i < count; i++) {
        double low = 0.0, high = 1.0, lam;
        const double golden = (sqrt(5.0) - 1.0) / 2.0;
        if (!(mid[i] < fmin(at_a[i], at_b[i]))) continue;
        if (mid[i] > COBOT_DOMAIN_TOLERANCE && !(parabola_minimum(at_a[i], mid[i], at_b[i]) < 0.5 * mid[i]))
            continue;
        for (iteration = 0; iteration < 40; iteration++) {
            double x = high - golden * (high - low), y = low + golden * (high - low);
            AT(x, ma);
            AT(y, mb);
            if (ma[i] < mb[i]) high = y;
            else low = x;
        }
        lam = 0.5 * (low + high);
        AT(lam, ma);
        if (!(ma[i] > COBOT_DOMAIN_TOLERANCE)) {
            return cobot_fail(m, "%s: the motion reached the edge of the domain within the step "
                              "(margin %.3g): %s", cobot_arch_name, ma[i], cobot_arch_domain_messages[i]);
        }
    }
#undef AT
    return 0;
}

/* R + (a) k, elementwise, as numpy's R + a * k. */
static void shifted(const double *R, double a, const double *k, int n, double *out)
{
    int j;
    for (j = 0; j < n; j++) {
        out[j] = R[j] + a * k[j];
    }
}

/* T at a stage: the coupling Jacobians at R (into J), the tangents of the angles given;
 * the disagreement and margin only when `margins` (the final estimate: k2, k3, k4 use T). */
static int stage_tangent(const CobotKinematics *k, const double *R, const CobotAngles *angles,
                         const double *reference, int margins, double *J, CobotTangent *out,
                         CobotMessage *m)
{
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    return margins ? cobot_task_tangent_at(k, J, angles, reference, out, m)
                   : cobot_task_direction_at(k, J, angles, reference, out, m);
}

/* cobot_integrate_motion; also the coupling Jacobians at R_out (J_out), the joint
 * coordinates there (q_out, with J in one call) and the tangents of phi_out (*angles_out,
 * whose phi points into phi_out), for the outputs at the end (each may be NULL).
 * The stages at the same angles share their tangents: k2 and k3 at phi + phi_dot dt / 2,
 * k4 and the final estimate at phi + phi_dot dt (as numpy computes them twice, bit for bit
 * the same). */
static int integrate_motion(const CobotKinematics *k, const double *R, const double *phi,
                            const double *T, const double *steering_rates, double s_dot, double h,
                            int substeps, double *R_out, double *phi_out, CobotTangent *estimate,
                            double *J_out, double *q_out, CobotAngles *angles_out,
                            CobotMessage *m)
{
    const int n = COBOT_N(k), p = COBOT_P(k);
    const double dt = h / substeps;
    double Rc[COBOT_MAX_TASK], phic[COBOT_MAX_CVTS], Tc[COBOT_MAX_TASK];
    double half[COBOT_MAX_CVTS], end[COBOT_MAX_CVTS], stage[COBOT_MAX_TASK], start[COBOT_MAX_TASK];
    double J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    CobotAngles at_half, at_end;
    CobotTangent k2, k3, k4, final;
    int step, j;
    memcpy(Rc, R, sizeof(double) * n);
    memcpy(phic, phi, sizeof(double) * p);
    memcpy(Tc, T, sizeof(double) * n);
    final.disagreement = 0.0;
    final.margin = 0.0;
    memcpy(final.T, T, sizeof(double) * n);
    for (step = 0; step < substeps; step++) {
        const double a = 0.5 * dt * s_dot, b = dt * s_dot, c = dt * s_dot / 6.0;
        for (j = 0; j < p; j++) {
            half[j] = phic[j] + steering_rates[j] * (0.5 * dt);
            end[j] = phic[j] + steering_rates[j] * dt;
        }
        /* the end's tangents exact (the state's angles, the outputs), the midpoint's from
         * them (a few ulps; one sin and cos less per wheel and substep) */
        cobot_angles(k, end, &at_end);
        cobot_angles_near(k, &at_end, half, &at_half);
        shifted(Rc, a, Tc, n, stage);
        if (stage_tangent(k, stage, &at_half, Tc, 0, J, &k2, m)) return 1;
        shifted(Rc, a, k2.T, n, stage);
        if (stage_tangent(k, stage, &at_half, Tc, 0, J, &k3, m)) return 1;
        shifted(Rc, b, k3.T, n, stage);
        if (stage_tangent(k, stage, &at_end, Tc, 0, J, &k4, m)) return 1;
        memcpy(start, Rc, sizeof(double) * n);
        for (j = 0; j < n; j++) {   /* R + (dt s_dot / 6) (k1 + 2 k2 + 2 k3 + k4) */
            Rc[j] = Rc[j] + c * (Tc[j] + 2.0 * k2.T[j] + 2.0 * k3.T[j] + k4.T[j]);
        }
        memcpy(phic, end, sizeof(double) * p);
        if (cobot_check_configuration(k, Rc, m)) return 1;
        if (chord_reaches_edge(k, start, Rc, m)) return 1;
        if (q_out != NULL && step == substeps - 1) {
            cobot_arch_joint_map_and_coupling_jacobians(Rc, k->parameters, q_out, J);
            if (cobot_task_tangent_at(k, J, &at_end, k4.T, &final, m)) return 1;
        } else if (stage_tangent(k, Rc, &at_end, k4.T, 1, J, &final, m)) {
            return 1;
        }
        memcpy(Tc, final.T, sizeof(double) * n);
    }
    memcpy(R_out, Rc, sizeof(double) * n);
    memcpy(phi_out, phic, sizeof(double) * p);
    *estimate = final;
    if (substeps < 1) {   /* no stage computed them (the public callers pass substeps >= 1) */
        double q[COBOT_MAX_JOINTS];
        cobot_arch_joint_map_and_coupling_jacobians(R_out, k->parameters, q_out ? q_out : q, J);
        cobot_angles(k, phi_out, &at_end);
    }
    if (J_out != NULL) {
        memcpy(J_out, J, sizeof(double) * 2 * p * n);
    }
    if (angles_out != NULL) {
        *angles_out = at_end;
        angles_out->phi = phi_out;
    }
    return 0;
}

int cobot_integrate_motion(const CobotKinematics *k, const double *R, const double *phi,
                           const double *T, const double *steering_rates, double s_dot, double h,
                           int substeps, double *R_out, double *phi_out, CobotTangent *estimate,
                           CobotMessage *m)
{
    return integrate_motion(k, R, phi, T, steering_rates, s_dot, h, substeps, R_out, phi_out,
                            estimate, NULL, NULL, NULL, m);
}

int cobot_motion_rates(const CobotKinematics *k, const double *R, const double *phi,
                       const double *reference, const double *steering_rates, double s_dot,
                       double *R_dot, double *phi_dot, CobotTangent *tangent, CobotMessage *m)
{
    const int n = COBOT_N(k), p = COBOT_P(k);
    int j;
    if (cobot_task_tangent(k, R, phi, reference, tangent, m)) return 1;
    for (j = 0; j < n; j++) R_dot[j] = s_dot * tangent->T[j];
    for (j = 0; j < p; j++) phi_dot[j] = steering_rates[j];
    return 0;
}

void cobot_plant_component_update_outputs(CobotPlantComponent *c, double s_dot)
{
    CobotPlantState *s = &c->state;
    cobot_arch_joint_map(s->R, c->kinematics->parameters, s->q);
    cobot_coupling_speeds(c->kinematics, s->R, s->T, s_dot, s->phi, s->u);
}

int cobot_plant_component_init(CobotPlantComponent *c, const CobotKinematics *k,
                               const double *R0, const double *phi0, int substeps,
                               CobotMessage *m)
{
    CobotTangent estimate;
    int i;
    memset(c, 0, sizeof *c);
    c->kinematics = k;
    if (cobot_check_configuration(k, R0, m)) return 1;
    for (i = 0; i < k->p; i++) {
        if (!isfinite(phi0[i])) {
            char text[COBOT_MESSAGE_SIZE / 2];
            cobot_format_vector(text, sizeof text, phi0, k->p);
            return cobot_fail(m, "initial steering angles phi must be finite, got %s", text);
        }
    }
    if (substeps < 1) {
        return cobot_fail(m, "substeps must be a positive integer, got %d", substeps);
    }
    c->substeps = substeps;
    memcpy(c->state.R, R0, sizeof(double) * k->n);
    memcpy(c->state.phi, phi0, sizeof(double) * k->p);
    if (cobot_task_tangent(k, c->state.R, c->state.phi, NULL, &estimate, m)) return 1;
    memcpy(c->state.T, estimate.T, sizeof(double) * k->n);
    c->state.disagreement = estimate.disagreement;
    cobot_plant_component_update_outputs(c, 0.0);
    return 0;
}

int cobot_plant_component_set_inputs(CobotPlantComponent *c, const double *steering_rates,
                                     double s_dot, CobotMessage *m)
{
    const int p = COBOT_P(c->kinematics);
    int i;
    for (i = 0; i < p; i++) {
        if (!isfinite(steering_rates[i])) {
            char text[COBOT_MESSAGE_SIZE / 2];
            cobot_format_vector(text, sizeof text, steering_rates, p);
            return cobot_fail(m, "plant input steering_rate must be finite, got %s", text);
        }
    }
    if (!isfinite(s_dot)) {
        return cobot_fail(m, "plant input operator_speed must be finite, got %g", s_dot);
    }
    memcpy(c->state.steering_rates, steering_rates, sizeof(double) * p);
    c->state.s_dot = s_dot;
    return 0;
}

int cobot_plant_component_advance(CobotPlantComponent *c, double h, CobotMessage *m)
{
    CobotPlantState *s = &c->state;
    const CobotKinematics *k = c->kinematics;
    CobotTangent estimate;
    CobotAngles angles;
    double R[COBOT_MAX_TASK], phi[COBOT_MAX_CVTS], J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    double q[COBOT_MAX_JOINTS];
    const int substeps = substeps_for(h, s->steering_rates, COBOT_P(k), s->s_dot, c->substeps, m);
    if (substeps == 0) return 1;
    if (integrate_motion(k, s->R, s->phi, s->T, s->steering_rates, s->s_dot, h, substeps, R, phi,
                         &estimate, J, q, &angles, m)) {
        return 1;
    }
    memcpy(s->R, R, sizeof(double) * COBOT_N(k));
    memcpy(s->phi, phi, sizeof(double) * COBOT_P(k));
    memcpy(s->T, estimate.T, sizeof(double) * COBOT_N(k));
    s->disagreement = estimate.disagreement;
    angles.phi = s->phi;
    /* cobot_plant_component_update_outputs(c, s->s_dot), with q, J and the tangents at the
     * end from the last stage */
    memcpy(s->q, q, sizeof(double) * k->N);
    cobot_coupling_speeds_at(k, J, &angles, s->T, s->s_dot, s->u);
    return 0;
}

/* For the force-driven plant (cobot_force_plant.c): the same substep choice and chord
 * check as the speed-driven one (declared in cobot_plant.h). */
int cobot_substeps_for(double h, const double *rates, int p, double speed, int least, CobotMessage *m)
{
    return substeps_for(h, rates, p, speed, least, m);
}

int cobot_chord_reaches_edge(const CobotKinematics *k, const double *a, const double *b, CobotMessage *m)
{
    return chord_reaches_edge(k, a, b, m);
}
