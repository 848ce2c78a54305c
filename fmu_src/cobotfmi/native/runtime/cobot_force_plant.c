/* cobot_force_plant.c - see cobot_force_plant.h. Comments name the Python it mirrors. */
#include "cobot_force_plant.h"

#include <math.h>
#include <string.h>

void cobot_task_inertia(int n, const int *is_angle, double mass, double rotational_inertia, double *M)
{
    int j;
    for (j = 0; j < n; j++) M[j] = is_angle[j] ? rotational_inertia : mass;
}

/* force.directional_inertia: m_T = T.M T, as float(T @ (M * T)). */
static double directional_inertia(const double *T, const double *M, int n)
{
    double MT[COBOT_MAX_TASK];
    int j;
    for (j = 0; j < n; j++) MT[j] = M[j] * T[j];
    return cobot_dot(T, MT, n);
}

int cobot_force_substeps_for(double h, const double *steering_rates, int p, double v,
                             const double *F, const double *M, int n, int least, CobotMessage *m)
{
    double smallest = M[0], bound;
    int j;
    if (!(h > 0.0 && isfinite(h))) {
        cobot_fail(m, "the step h must be a positive finite time in s, got %g", h);
        return 0;
    }
    for (j = 1; j < n; j++) smallest = fmin(smallest, M[j]);
    bound = fabs(v) + h * sqrt(cobot_dot(F, F, n)) / sqrt(smallest);
    return cobot_substeps_for(h, steering_rates, p, bound, least, m);
}

/* The stage derivatives of integrate_force_motion's rates(T, w): v, w', W', D'. */
static void stage_rates(const double *T, double w, const double *F, const double *M, double b, int n,
                        double *v, double *a, double *P, double *L)
{
    const double s = sqrt(directional_inertia(T, M, n));
    const double TF = cobot_dot(T, F, n);
    *v = w / s;
    *a = (TF - b * *v) / s;
    *P = *v * TF;
    *L = b * *v * *v;
}

int cobot_integrate_force_motion(const CobotKinematics *k, const double *R, const double *phi,
                                 const double *T, const double *steering_rates, const double *F,
                                 const double *M, double b, double *w, double *W, double *D,
                                 double h, int substeps, double *R_out, double *phi_out,
                                 CobotTangent *estimate, CobotMessage *m)
{
    const int n = k->n, p = k->p;
    const double dt = h / substeps;
    double Rc[COBOT_MAX_TASK], phic[COBOT_MAX_CVTS], Tc[COBOT_MAX_TASK];
    double half[COBOT_MAX_CVTS], end[COBOT_MAX_CVTS], stage[COBOT_MAX_TASK], start[COBOT_MAX_TASK];
    double wc = *w, Wc = *W, Dc = *D;
    CobotTangent t2, t3, t4, final;
    int step, j;
    memcpy(Rc, R, sizeof(double) * n);
    memcpy(phic, phi, sizeof(double) * p);
    memcpy(Tc, T, sizeof(double) * n);
    final.disagreement = 0.0;
    final.margin = 0.0;
    memcpy(final.T, T, sizeof(double) * n);
    for (step = 0; step < substeps; step++) {
        double v1, a1, P1, L1, v2, a2, P2, L2, v3, a3, P3, L3, v4, a4, P4, L4, c;
        for (j = 0; j < p; j++) {
            half[j] = phic[j] + steering_rates[j] * (0.5 * dt);
            end[j] = phic[j] + steering_rates[j] * dt;
        }
        stage_rates(Tc, wc, F, M, b, n, &v1, &a1, &P1, &L1);
        for (j = 0; j < n; j++) stage[j] = Rc[j] + (0.5 * dt * v1) * Tc[j];
        if (cobot_task_tangent(k, stage, half, Tc, &t2, m)) return 1;
        stage_rates(t2.T, wc + 0.5 * dt * a1, F, M, b, n, &v2, &a2, &P2, &L2);
        for (j = 0; j < n; j++) stage[j] = Rc[j] + (0.5 * dt * v2) * t2.T[j];
        if (cobot_task_tangent(k, stage, half, Tc, &t3, m)) return 1;
        stage_rates(t3.T, wc + 0.5 * dt * a2, F, M, b, n, &v3, &a3, &P3, &L3);
        for (j = 0; j < n; j++) stage[j] = Rc[j] + (dt * v3) * t3.T[j];
        if (cobot_task_tangent(k, stage, end, Tc, &t4, m)) return 1;
        stage_rates(t4.T, wc + dt * a3, F, M, b, n, &v4, &a4, &P4, &L4);
        memcpy(phic, end, sizeof(double) * p);
        memcpy(start, Rc, sizeof(double) * n);
        c = dt / 6.0;
        for (j = 0; j < n; j++) {   /* R + (dt/6) (v1 T1 + (2 v2) T2 + (2 v3) T3 + v4 T4) */
            Rc[j] = Rc[j] + c * (v1 * Tc[j] + (2.0 * v2) * t2.T[j] + (2.0 * v3) * t3.T[j] + v4 * t4.T[j]);
        }
        wc = wc + c * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        Wc = Wc + c * (P1 + 2.0 * P2 + 2.0 * P3 + P4);
        Dc = Dc + c * (L1 + 2.0 * L2 + 2.0 * L3 + L4);
        if (cobot_check_configuration(k, Rc, m)) return 1;
        if (cobot_chord_reaches_edge(k, start, Rc, m)) return 1;
        if (cobot_task_tangent(k, Rc, phic, t4.T, &final, m)) return 1;
        memcpy(Tc, final.T, sizeof(double) * n);
    }
    memcpy(R_out, Rc, sizeof(double) * n);
    memcpy(phi_out, phic, sizeof(double) * p);
    *w = wc;
    *W = Wc;
    *D = Dc;
    *estimate = final;
    return 0;
}

void cobot_force_plant_update_outputs(CobotForcePlant *c)
{
    CobotForcePlantState *s = &c->state;
    const CobotKinematics *k = c->base.kinematics;
    const int n = k->n;
    int j;
    s->v = s->w / sqrt(directional_inertia(s->base.T, c->M, n));   /* speed_from_energy_state */
    for (j = 0; j < n; j++) s->R_dot[j] = s->v * s->base.T[j];
    s->kinetic_energy = 0.5 * s->w * s->w;
    cobot_arch_joint_map(s->base.R, k->parameters, s->base.q);
    cobot_coupling_speeds(k, s->base.R, s->base.T, s->v, s->base.phi, s->base.u);
}

int cobot_force_plant_init(CobotForcePlant *c, const CobotKinematics *k, const double *R0,
                           const double *phi0, const double *M, double damping, double v_start,
                           int substeps, CobotMessage *m)
{
    const int n = k->n;
    int j;
    memset(c, 0, sizeof *c);
    if (cobot_plant_component_init(&c->base, k, R0, phi0, substeps, m)) return 1;   /* CobotMotion */
    for (j = 0; j < n; j++) {
        if (!isfinite(M[j])) {
            char text[COBOT_MESSAGE_SIZE / 2];
            cobot_format_vector(text, sizeof text, M, n);
            return cobot_fail(m, "task inertia M must be finite, got %s", text);
        }
    }
    for (j = 0; j < n; j++) {
        if (!(M[j] > 0.0)) {
            char text[COBOT_MESSAGE_SIZE / 2];
            cobot_format_vector(text, sizeof text, M, n);
            return cobot_fail(m, "task inertia M must be > 0 (kg, kg m^2), got %s", text);
        }
    }
    if (!(isfinite(damping) && damping >= 0.0)) {
        return cobot_fail(m, "damping must be finite and >= 0 N s/m, got %.17g", damping);
    }
    if (!isfinite(v_start)) {
        return cobot_fail(m, "v_start must be finite (m/s), got %g", v_start);
    }
    memcpy(c->M, M, sizeof(double) * n);
    c->damping = damping;
    c->state.base = c->base.state;
    c->state.w = sqrt(directional_inertia(c->state.base.T, c->M, n)) * v_start;   /* energy_state */
    cobot_force_plant_update_outputs(c);
    return 0;
}

int cobot_force_plant_set_inputs(CobotForcePlant *c, const double *steering_rates, const double *F,
                                 CobotMessage *m)
{
    const CobotKinematics *k = c->base.kinematics;
    char text[COBOT_MESSAGE_SIZE / 2];
    int j;
    for (j = 0; j < k->p; j++) {
        if (!isfinite(steering_rates[j])) {
            cobot_format_vector(text, sizeof text, steering_rates, k->p);
            return cobot_fail(m, "plant input steering_rate must be finite, got %s", text);
        }
    }
    for (j = 0; j < k->n; j++) {
        if (!isfinite(F[j])) {
            cobot_format_vector(text, sizeof text, F, k->n);
            return cobot_fail(m, "plant input operator_force (N, or N m per angle coordinate) must be "
                              "finite, got %s", text);
        }
    }
    memcpy(c->state.base.steering_rates, steering_rates, sizeof(double) * k->p);
    memcpy(c->state.force, F, sizeof(double) * k->n);
    return 0;
}

int cobot_force_plant_advance(CobotForcePlant *c, double h, CobotMessage *m)
{
    CobotForcePlantState *s = &c->state;
    const CobotKinematics *k = c->base.kinematics;
    CobotTangent estimate;
    double R[COBOT_MAX_TASK], phi[COBOT_MAX_CVTS], w = s->w, W = s->W, D = s->D;
    const int substeps = cobot_force_substeps_for(h, s->base.steering_rates, k->p, s->v, s->force, c->M,
                                                  k->n, c->base.substeps, m);
    if (substeps == 0) return 1;
    if (cobot_integrate_force_motion(k, s->base.R, s->base.phi, s->base.T, s->base.steering_rates,
                                     s->force, c->M, c->damping, &w, &W, &D, h, substeps, R, phi,
                                     &estimate, m)) {
        return 1;
    }
    memcpy(s->base.R, R, sizeof(double) * k->n);
    memcpy(s->base.phi, phi, sizeof(double) * k->p);
    memcpy(s->base.T, estimate.T, sizeof(double) * k->n);
    s->base.disagreement = estimate.disagreement;
    s->w = w;
    s->W = W;
    s->D = D;
    cobot_force_plant_update_outputs(c);
    return 0;
}
