/* cobot_plant.h - the cobot model in steering space (Fig. 7, right) in C.
 *
 * Mirrors core/loop.py (integrate_motion, CobotMotion) and core/components.py
 * (CobotComponent) operation for operation. Functions that can fail return 0 on
 * success, 1 with a message in *m otherwise; on failure the state is unchanged.
 */
#ifndef COBOT_PLANT_H
#define COBOT_PLANT_H

#include "cobot_kinematics.h"

/* integrate_motion: phi(t) = phi + phi_dot (t - t0); R_dot = T(R, phi(t)) s_dot by
 * classical Runge-Kutta in `substeps` steps over h seconds, from R, phi with allowed
 * direction T. Writes R_out, phi_out and the final estimate (may alias R, phi). */
int cobot_integrate_motion(const CobotKinematics *k, const double *R, const double *phi,
                           const double *T, const double *steering_rates, double s_dot, double h,
                           int substeps, double *R_out, double *phi_out, CobotTangent *estimate,
                           CobotMessage *m);

/* core/loop.py motion_rates: the right-hand side of the cobot's motion (eq. 2) that
 * integrate_motion's Runge-Kutta stages evaluate, for a variable-step integrator (model
 * exchange): R_dot = T(R, phi) s_dot with T the task tangent of cobot_task_tangent
 * oriented along `reference`, phi_dot = the steering rates. Also the tangent estimate
 * (T, disagreement, margin) at (R, phi); 1 (and *m) where T has no value. */
int cobot_motion_rates(const CobotKinematics *k, const double *R, const double *phi,
                       const double *reference, const double *steering_rates, double s_dot,
                       double *R_dot, double *phi_dot, CobotTangent *tangent, CobotMessage *m);

/* core/loop.py substeps_for: the Runge-Kutta substeps for a step of h s with these
 * steering rates (p of them) and a speed bound; 0 with the message when refused. */
int cobot_substeps_for(double h, const double *rates, int p, double speed, int least, CobotMessage *m);

/* core/loop.py _check_chord: 1 (and *m) if the chord from a to b reaches the domain's edge. */
int cobot_chord_reaches_edge(const CobotKinematics *k, const double *a, const double *b, CobotMessage *m);

/* The whole dynamic state and outputs of CobotComponent, as plain values. */
typedef struct CobotPlantState {
    double R[COBOT_MAX_TASK], phi[COBOT_MAX_CVTS], T[COBOT_MAX_TASK];
    double disagreement;
    double steering_rates[COBOT_MAX_CVTS], s_dot;   /* inputs held over the last step */
    double q[COBOT_MAX_JOINTS];                      /* joint coordinates at R */
    double u[COBOT_MAX_CVTS];                        /* coupling speeds over the last step */
} CobotPlantState;

typedef struct CobotPlantComponent {
    const CobotKinematics *kinematics;   /* not owned */
    int substeps;
    CobotPlantState state;
} CobotPlantComponent;

int  cobot_plant_component_init(CobotPlantComponent *c, const CobotKinematics *k,
                                const double *R0, const double *phi0, int substeps,
                                CobotMessage *m);
int  cobot_plant_component_set_inputs(CobotPlantComponent *c, const double *steering_rates,
                                      double s_dot, CobotMessage *m);
int  cobot_plant_component_advance(CobotPlantComponent *c, double h, CobotMessage *m);
/* q from R and u from R, T, phi and s_dot (CobotComponent._update_outputs). */
void cobot_plant_component_update_outputs(CobotPlantComponent *c, double s_dot);

#endif
