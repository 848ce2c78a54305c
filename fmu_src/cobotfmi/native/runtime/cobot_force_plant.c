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

#define CREEP_TURN_STEP 1e-6   /* force.CREEP_TURN_STEP (s) */

int cobot_constraint_force(const CobotKinematics *k, const double *R, const double *phi,
                           const double *T, double v, const double *steering_rates,
                           const double *F, const double *M, double b, double *Fc, CobotMessage *m)
{
    const int n = k->n, p = k->p;
    double largest = 0.0, eps, Rp[COBOT_MAX_TASK], Rm[COBOT_MAX_TASK];
    double phip[COBOT_MAX_CVTS], phim[COBOT_MAX_CVTS], T_dot[COBOT_MAX_TASK], MT[COBOT_MAX_TASK];
    double m_T, v_dot, TF, TMTd, TFc;
    CobotTangent plus, minus;
    int j;
    for (j = 0; j < p; j++) if (fabs(steering_rates[j]) > largest) largest = fabs(steering_rates[j]);
    eps = CREEP_TURN_STEP / (1.0 + fabs(v) + largest);
    for (j = 0; j < n; j++) {
        Rp[j] = R[j] + (eps * v) * T[j];
        Rm[j] = R[j] - (eps * v) * T[j];
    }
    for (j = 0; j < p; j++) {
        phip[j] = phi[j] + eps * steering_rates[j];
        phim[j] = phi[j] - eps * steering_rates[j];
    }
    if (cobot_task_tangent(k, Rp, phip, T, &plus, m) || cobot_task_tangent(k, Rm, phim, T, &minus, m)) {
        return 1;
    }
    for (j = 0; j < n; j++) T_dot[j] = (plus.T[j] - minus.T[j]) / (2.0 * eps);
    m_T = directional_inertia(T, M, n);
    TF = cobot_dot(T, F, n);
    for (j = 0; j < n; j++) MT[j] = M[j] * T_dot[j];
    TMTd = cobot_dot(T, MT, n);
    v_dot = (TF - b * v - v * TMTd) / m_T;
    for (j = 0; j < n; j++) Fc[j] = M[j] * (v_dot * T[j] + v * T_dot[j]) - F[j] + (b * v) * T[j];
    TFc = cobot_dot(T, Fc, n);
    for (j = 0; j < n; j++) Fc[j] -= T[j] * TFc;
    return 0;
}

/* Gaussian elimination with partial pivoting: x = G^-1 y, G n x n (row-major, destroyed). */
static int solve_small(double *G, double *y, int n, double *x)
{
    int i, j, r, best;
    for (i = 0; i < n; i++) {
        best = i;
        for (r = i + 1; r < n; r++) if (fabs(G[r * n + i]) > fabs(G[best * n + i])) best = r;
        if (!(fabs(G[best * n + i]) > 0.0)) return 1;
        if (best != i) {
            double t;
            for (j = 0; j < n; j++) { t = G[i * n + j]; G[i * n + j] = G[best * n + j]; G[best * n + j] = t; }
            t = y[i]; y[i] = y[best]; y[best] = t;
        }
        for (r = i + 1; r < n; r++) {
            const double f = G[r * n + i] / G[i * n + i];
            for (j = i; j < n; j++) G[r * n + j] -= f * G[i * n + j];
            y[r] -= f * y[i];
        }
    }
    for (i = n - 1; i >= 0; i--) {
        double acc = y[i];
        for (j = i + 1; j < n; j++) acc -= G[i * n + j] * x[j];
        x[i] = acc / G[i * n + i];
    }
    return 0;
}

int cobot_lateral_forces(const CobotKinematics *k, const double *R, const double *phi,
                         const double *T, const double *Fc, const double *stiffness, double *lam,
                         CobotMessage *m)
{
    const int n = k->n, p = k->p;
    double J[COBOT_MAX_CVTS * 2 * COBOT_MAX_TASK], A[COBOT_MAX_CVTS * COBOT_MAX_TASK];
    double K[COBOT_MAX_CVTS], G[COBOT_MAX_TASK * COBOT_MAX_TASK], y[COBOT_MAX_TASK], x[COBOT_MAX_TASK];
    int i, a, c, all_positive = stiffness != NULL;
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    for (i = 0; i < p; i++) {
        double t[2];
        cobot_cvt_tangent(k, i, phi[i], t);
        for (a = 0; a < n; a++) A[i * n + a] = -t[1] * J[(i * 2) * n + a] + t[0] * J[(i * 2 + 1) * n + a];
        if (stiffness == NULL || !(stiffness[i] > 0.0)) all_positive = 0;
    }
    for (i = 0; i < p; i++) K[i] = all_positive ? stiffness[i] : 1.0;
    for (a = 0; a < n; a++) {
        for (c = 0; c < n; c++) {
            double acc = 0.0;
            for (i = 0; i < p; i++) acc += A[i * n + a] * (K[i] * A[i * n + c]);
            G[a * n + c] = acc + T[a] * T[c];
        }
        y[a] = Fc[a];
    }
    if (solve_small(G, y, n, x)) return cobot_fail(m, "lateral_forces: the constraint matrix is singular");
    for (i = 0; i < p; i++) lam[i] = K[i] * cobot_dot(A + i * n, x, n);
    return 0;
}

void cobot_creep_angles(const CobotKinematics *k, const double *R, const double *phi,
                        const double *T, double v, const double *lam, const double *stiffness,
                        double *delta)
{
    double u[COBOT_MAX_CVTS];
    int i;
    cobot_coupling_speeds(k, R, T, v >= 0.0 ? 1.0 : -1.0, phi, u);
    for (i = 0; i < k->p; i++) {
        delta[i] = 0.0;
        if (stiffness[i] > 0.0) {
            const double sense = u[i] >= 0.0 ? 1.0 : -1.0;
            delta[i] = -sense * lam[i] / stiffness[i] / cobot_cvt_beta_rate(k, i, phi[i]);
        }
    }
}

int cobot_creep_step(const CobotKinematics *k, const double *R, const double *phi, const double *T,
                     double v, const double *steering_rates, const double *F, const double *M,
                     double b, const double *previous, const double *stiffness, double *delta,
                     double *lam, double *T_start, CobotMessage *m)
{
    double realised[COBOT_MAX_CVTS], Fc[COBOT_MAX_TASK], start[COBOT_MAX_CVTS];
    CobotTangent estimate;
    int i;
    for (i = 0; i < k->p; i++) realised[i] = phi[i] + previous[i];
    if (cobot_constraint_force(k, R, realised, T, v, steering_rates, F, M, b, Fc, m)
        || cobot_lateral_forces(k, R, realised, T, Fc, stiffness, lam, m)) {
        return 1;
    }
    cobot_creep_angles(k, R, realised, T, v, lam, stiffness, delta);
    for (i = 0; i < k->p; i++) start[i] = phi[i] + delta[i];
    if (cobot_task_tangent(k, R, start, T, &estimate, m)) return 1;
    memcpy(T_start, estimate.T, sizeof(double) * k->n);
    return 0;
}

int cobot_force_plant_set_creep(CobotForcePlant *c, const double *stiffness, CobotMessage *m)
{
    const int p = c->base.kinematics->p;
    int i;
    c->has_creep = 0;
    for (i = 0; i < p; i++) {
        const double C = stiffness == NULL ? 0.0 : stiffness[i];
        if (!(isfinite(C) && C >= 0.0)) {
            return cobot_fail(m, "creep_stiffness[%d] = %g N/rad; expected a finite stiffness >= 0 "
                              "(0: a rigid CVT)", i + 1, C);
        }
        c->creep_stiffness[i] = C;
        if (C > 0.0) c->has_creep = 1;
    }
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
    if (c->has_creep) {
        double realised[COBOT_MAX_CVTS];
        int i;
        for (i = 0; i < k->p; i++) realised[i] = s->base.phi[i] + s->creep[i];
        cobot_coupling_speeds(k, s->base.R, s->base.T, s->v, realised, s->base.u);
    } else {
        cobot_coupling_speeds(k, s->base.R, s->base.T, s->v, s->base.phi, s->base.u);
    }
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
    if (c->has_creep) {   /* ForceCobotComponent._advance_creeping */
        double delta[COBOT_MAX_CVTS], lam[COBOT_MAX_CVTS], T_start[COBOT_MAX_TASK];
        double realised[COBOT_MAX_CVTS], u[COBOT_MAX_CVTS], heat = 0.0;
        int i;
        if (cobot_creep_step(k, s->base.R, s->base.phi, s->base.T, s->v, s->base.steering_rates,
                             s->force, c->M, c->damping, s->creep, c->creep_stiffness, delta, lam,
                             T_start, m)) {
            return 1;
        }
        for (i = 0; i < k->p; i++) realised[i] = s->base.phi[i] + delta[i];
        cobot_coupling_speeds(k, s->base.R, T_start, s->v, realised, u);
        for (i = 0; i < k->p; i++) {
            const double alpha = delta[i] * cobot_cvt_beta_rate(k, i, realised[i]);
            heat += c->creep_stiffness[i] * alpha * alpha * fabs(u[i]);
        }
        if (cobot_integrate_force_motion(k, s->base.R, realised, T_start, s->base.steering_rates,
                                         s->force, c->M, c->damping, &w, &W, &D, h, substeps, R,
                                         phi, &estimate, m)) {
            return 1;
        }
        for (i = 0; i < k->p; i++) phi[i] -= delta[i];
        memcpy(s->creep, delta, sizeof(double) * k->p);
        memcpy(s->lateral_force, lam, sizeof(double) * k->p);
        s->creep_dissipation += h * heat;
    } else if (cobot_integrate_force_motion(k, s->base.R, s->base.phi, s->base.T,
                                            s->base.steering_rates, s->force, c->M, c->damping,
                                            &w, &W, &D, h, substeps, R, phi, &estimate, m)) {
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
