/* cobot_force_plant.h - the force-driven cobot in C: the mirror of
 * core/loop.py (force_substeps_for, integrate_force_motion) and core/components.py
 * (ForceCobotComponent), operation for operation.
 *
 * Task inertia M = diag(M_k) (kg per length coordinate, kg m^2 per angle coordinate),
 * damping b (N s/m) along the motion, operator force F (N, or N m per angle coordinate).
 * The cobot moves along its allowed direction only, R' = v T, and its kinetic energy
 * E = m_T v^2 / 2 (m_T = T.M T) obeys dE/dt = v T.F - b v^2 (the constraint forces do no
 * work). State: R, phi, the energy state w = sqrt(m_T) v (E = w^2/2), the work W of F and
 * the damping loss D (J); at every Runge-Kutta stage T = T(R, phi), s = sqrt(m_T),
 * v = w/s and
 *     R' = v T,  w' = (T.F - b v)/s,  W' = v T.F,  D' = b v^2.
 * Functions that can fail return 0 on success, 1 with a message in *m otherwise; on
 * failure the state is unchanged.
 */
#ifndef COBOT_FORCE_PLANT_H
#define COBOT_FORCE_PLANT_H

#include "cobot_plant.h"

/* integrate_force_motion: over h seconds with the steering rates and F held, in
 * `substeps` RK4 steps on (R, w, W, D); writes R_out, phi_out, *w, *W, *D and the
 * final estimate of T (R_out, phi_out may alias R, phi). */
int cobot_integrate_force_motion(const CobotKinematics *k, const double *R, const double *phi,
                                 const double *T, const double *steering_rates, const double *F,
                                 const double *M, double b, double *w, double *W, double *D,
                                 double h, int substeps, double *R_out, double *phi_out,
                                 CobotTangent *estimate, CobotMessage *m);

/* force_substeps_for: substeps_for with the speed bound |v| + h |F| / sqrt(min M_k). */
int cobot_force_substeps_for(double h, const double *steering_rates, int p, double v,
                             const double *F, const double *M, int n, int least, CobotMessage *m);

/* The state and outputs of ForceCobotComponent beyond those of the speed-driven plant
 * (base: R, phi, T, disagreement, steering_rates, q, u at speed v; base.s_dot unused). */
typedef struct CobotForcePlantState {
    CobotPlantState base;
    double force[COBOT_MAX_TASK];    /* F held over the last step */
    double w, W, D;                  /* energy state (sqrt(J)), work and dissipation (J) */
    double v;                        /* outputs: speed along T (length unit/s), */
    double R_dot[COBOT_MAX_TASK];    /* v T, */
    double kinetic_energy;           /* w^2 / 2 (J) */
    double creep[COBOT_MAX_CVTS];    /* kinematic creep delta_i held over the last step (rad), */
    double lateral_force[COBOT_MAX_CVTS];  /* lambda_i it came from (N), */
    double creep_dissipation;        /* contact heat, sum C_i alpha_i^2 |u_i| dt (J) */
} CobotForcePlantState;

typedef struct CobotForcePlant {
    CobotPlantComponent base;        /* kinematics, substeps; base.state unused */
    double M[COBOT_MAX_TASK];        /* diagonal task inertia */
    double damping;                  /* b (N s/m) */
    int has_creep;                   /* some creep_stiffness[i] > 0 */
    double creep_stiffness[COBOT_MAX_CVTS];   /* C_i (N/rad), 0 = rigid */
    CobotForcePlantState state;
} CobotForcePlant;

/* ForceCobotComponent(kinematics, R0, phi0, M, damping, v_start, substeps). */
int cobot_force_plant_init(CobotForcePlant *c, const CobotKinematics *k, const double *R0,
                           const double *phi0, const double *M, double damping, double v_start,
                           int substeps, CobotMessage *m);
int cobot_force_plant_set_inputs(CobotForcePlant *c, const double *steering_rates, const double *F,
                                 CobotMessage *m);
int cobot_force_plant_advance(CobotForcePlant *c, double h, CobotMessage *m);
/* v, R_dot, E, q and u from the state (ForceCobotComponent._update_outputs). */
void cobot_force_plant_update_outputs(CobotForcePlant *c);

/* Kinematic creep (core/force.py; docs/force.md, "Kinematic creep").
 * constraint_force: F_c = M R'' - F + b v T projected normal to T, T' by a central
 * difference of task_tangent along (v T, steering rates). */
int cobot_constraint_force(const CobotKinematics *k, const double *R, const double *phi,
                           const double *T, double v, const double *steering_rates,
                           const double *F, const double *M, double b, double *Fc, CobotMessage *m);
/* lateral_forces: lambda = K A (A^T K A + T T^T)^-1 F_c, rows a_i = n_i^T J_i. */
int cobot_lateral_forces(const CobotKinematics *k, const double *R, const double *phi,
                         const double *T, const double *Fc, const double *stiffness, double *lam,
                         CobotMessage *m);
/* creep_angles: delta_i = -sign(u_i) lambda_i / C_i / (d beta_i / d phi_i), 0 where C_i = 0. */
void cobot_creep_angles(const CobotKinematics *k, const double *R, const double *phi,
                        const double *T, double v, const double *lam, const double *stiffness,
                        double *delta);
/* creep_step: delta and lambda on phi + previous, and T_start = T(R, phi + delta). */
int cobot_creep_step(const CobotKinematics *k, const double *R, const double *phi, const double *T,
                     double v, const double *steering_rates, const double *F, const double *M,
                     double b, const double *previous, const double *stiffness, double *delta,
                     double *lam, double *T_start, CobotMessage *m);
/* Set the creep stiffnesses (after init; all 0 or NULL: rigid). Fails on C_i < 0 or NaN. */
int cobot_force_plant_set_creep(CobotForcePlant *c, const double *stiffness, CobotMessage *m);

/* The task inertia diagonal (force.task_inertia): M_k = mass for a length coordinate,
 * rotational_inertia for an angle coordinate (is_angle[k] non-zero: unit "rad"). */
void cobot_task_inertia(int n, const int *is_angle, double mass, double rotational_inertia, double *M);

#endif
