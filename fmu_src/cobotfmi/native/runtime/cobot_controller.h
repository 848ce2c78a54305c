/* cobot_controller.h - the path-following steering controller in C.
 *
 * Mirrors, operation for operation, core/controller.py (check_pole_pair, gains_from_poles,
 * linearizing_input, PathFollowingLaw), core/loop.py (SteeringLaw with the
 * wheel agreement of redundant cobots and the steering-rate limit) and
 * core/components.py (SteeringComponent with its dynamic extension s_p, s_p' and the
 * prediction for Jacobi masters). Paths come from cobot_paths.h. Functions that can fail
 * return 0 on success, 1 with a message in *m otherwise.
 */
#ifndef COBOT_CONTROLLER_H
#define COBOT_CONTROLLER_H

#include "cobot_kinematics.h"
#include "cobot_paths.h"

/* -- outer loop (controller.py) ------------------------------------------------------ */

/* check_pole_pair: two poles (re[k] + i im[k]) in the open left half-plane, real or a
 * conjugate pair; the canonical pair into out_re, out_im. */
int cobot_check_pole_pair(const double re[2], const double im[2], double out_re[2],
                          double out_im[2], CobotMessage *m);

/* gains_from_poles: k_p (1/m^2) and k_d (1/m) of nu = -k_p dR - k_d dR'. */
int cobot_gains_from_poles(const double re[2], const double im[2], double *k_p, double *k_d,
                           CobotMessage *m);

/* check_pole_triple: three poles in the open left half-plane, three real or a conjugate
 * pair and a real one; canonical into out_re, out_im (the pair first, then the real one;
 * three real ones in decreasing order). */
int cobot_check_pole_triple(const double re[3], const double im[3], double out_re[3],
                            double out_im[3], CobotMessage *m);

/* integral_gains_from_poles: k_i (1/m^3), k_p (1/m^2), k_d (1/m) of
 * nu = -k_i z - k_p dR - k_d dR' (docs/integral.md). */
int cobot_integral_gains_from_poles(const double re[3], const double im[3], double *k_i,
                                    double *k_p, double *k_d, CobotMessage *m);

typedef struct CobotPathController {
    CobotPath *path;                 /* not owned */
    double k_p, k_d;
    double singularity_threshold;    /* smallest |T . T_p| used in M^-1 */
    int integral;                    /* outer_loop "integral" (0: the paper's loop) */
    double k_i;                      /* integral gain (1/m^3); 0 for the paper's loop */
} CobotPathController;

/* What the controller computes at one instant (ControlCommand). */
typedef struct CobotCommand {
    double kN[COBOT_MAX_TASK];       /* commanded curvature vector, eq. (37) */
    double s_p_ddot;                 /* eq. (36) */
    double R_p[COBOT_MAX_TASK], T_p[COBOT_MAX_TASK], kN_p[COBOT_MAX_TASK];
    double dR[COBOT_MAX_TASK], dR_prime[COBOT_MAX_TASK];   /* eq. (34) */
    double margin;                   /* T . T_p */
    int limited;                     /* |T . T_p| below the threshold */
} CobotCommand;

int cobot_path_controller_init(CobotPathController *c, CobotPath *path, double k_p, double k_d,
                               double singularity_threshold, CobotMessage *m);

/* PathFollowingLaw(outer_loop="integral", gains=(k_i, k_p, k_d)). */
int cobot_path_controller_init_integral(CobotPathController *c, CobotPath *path, double k_i,
                                        double k_p, double k_d, double singularity_threshold,
                                        CobotMessage *m);

/* linearizing_input, eqs. (36)-(39). */
void cobot_linearizing_input(int n, const double *T, const double *T_p, const double *kN_p,
                             double s_p_prime, const double *nu, double singularity_threshold,
                             double *kN, double *s_p_ddot, double *margin, int *limited);

/* PathFollowingLaw.command, eqs. (34)-(40); z the integral loop's state (NULL: 0). */
void cobot_controller_command(const CobotPathController *c, int n, const double *R,
                              const double *T, double s_p, double s_p_prime, const double *z,
                              CobotCommand *out);

/* PathFollowingLaw.initial_state: s_p (closest point unless given) and
 * s_p' (T . T_p unless given); NULL means "not given". */
void cobot_controller_initial_state(const CobotPathController *c, int n, const double *R,
                                    const double *T, const double *s_p_given,
                                    const double *s_p_prime_given, double *s_p,
                                    double *s_p_prime);

/* -- steering controller (loop.SteeringLaw) ------------------------------------ */

typedef struct CobotSteering {
    const CobotKinematics *kinematics;   /* not owned */
    CobotPathController controller;
    double agreement_gain;               /* 1/m */
    double steering_rate_limit;          /* rad/s; INFINITY for none */
} CobotSteering;

typedef struct CobotSteeringOutput {
    double steering_rates[COBOT_MAX_CVTS];
    double T[COBOT_MAX_TASK];
    CobotCommand command;
    double disagreement;
    double s_p_rate, s_p_prime_rate;
    int rate_limited;
    int integrating;                     /* SteeringOutput.integrating */
    double integral_rate[COBOT_MAX_TASK];   /* dz/dt (0 while limited or the paper's loop) */
} CobotSteeringOutput;

int cobot_steering_init(CobotSteering *s, const CobotKinematics *kinematics,
                        const CobotPathController *controller, double agreement_gain,
                        double steering_rate_limit, CobotMessage *m);

/* SteeringLaw.evaluate (T_reference may be NULL), z = None. */
int cobot_steering_evaluate(const CobotSteering *s, const double *R, const double *phi,
                            double s_dot, double s_p, double s_p_prime,
                            const double *T_reference, CobotSteeringOutput *out, CobotMessage *m);

/* SteeringLaw.evaluate(..., z) with the integral loop's state z (NULL: 0). */
int cobot_steering_evaluate_integral(const CobotSteering *s, const double *R, const double *phi,
                                     double s_dot, double s_p, double s_p_prime, const double *z,
                                     const double *T_reference, CobotSteeringOutput *out,
                                     CobotMessage *m);

/* SteeringLaw.agreement_errors: phi_i* - phi_i (rad). */
int cobot_agreement_errors(const CobotSteering *s, const double *R, const double *T,
                           const double *phi, double *errors, CobotMessage *m);

/* loop.finish_steering_rates, the last two stages of every steering law (path following
 * in cobot_steering_evaluate, free and walls mode in cobot_walls.c): for a redundant cobot
 * the agreement term agreement_gain |s_dot| (phi_i* - phi_i), then the clip to the
 * steering-rate limit, on rates[p] in place; *limited = 1 when a rate was clipped. Only
 * s->kinematics, agreement_gain and steering_rate_limit are read. */
int cobot_finish_steering_rates(const CobotSteering *s, const double *R, const double *T,
                                const double *phi, double s_dot, double *rates, int *limited,
                                CobotMessage *m);

/* -- co-simulation component (components.SteeringComponent) ------------------------- */

/* Everything that changes over time: plain values, so that it can be copied as bytes. */
typedef struct CobotControllerState {
    double R[COBOT_MAX_TASK], phi[COBOT_MAX_CVTS], s_dot;
    int has_s_p, has_s_p_prime;          /* None in Python until initialize() */
    double s_p, s_p_prime;
    double z[COBOT_MAX_TASK];            /* the integral loop's state (0 for the paper's) */
    int has_T_reference;
    double T_reference[COBOT_MAX_TASK];
    int has_closest;
    double closest_s;
    int has_prediction;                  /* what predict_inputs needs */
    double prediction_R[COBOT_MAX_TASK], prediction_phi[COBOT_MAX_CVTS];
    double prediction_T[COBOT_MAX_TASK], prediction_rates[COBOT_MAX_CVTS];
    double prediction_s_dot, prediction_h;
    int has_output;                      /* the cached output for the current inputs */
    CobotSteeringOutput output;
} CobotControllerState;

typedef struct CobotControllerComponent {
    CobotSteering steering;
    int path_is_helix;                   /* the closest-point search starts from the last one */
    CobotControllerState state;
} CobotControllerComponent;

/* s_p0, s_p_prime0: NULL for the defaults taken from the first inputs. */
void cobot_controller_component_init(CobotControllerComponent *c, const CobotSteering *steering,
                                     int path_is_helix, const double *s_p0,
                                     const double *s_p_prime0);
int  cobot_controller_component_set_inputs(CobotControllerComponent *c, const double *R,
                                           const double *phi, double s_dot, CobotMessage *m);
int  cobot_controller_component_initialize(CobotControllerComponent *c, CobotMessage *m);
/* The output for the current inputs (computed once, then cached). */
int  cobot_controller_component_output(CobotControllerComponent *c,
                                       const CobotSteeringOutput **out, CobotMessage *m);
double cobot_controller_component_path_distance(CobotControllerComponent *c);
/* applied_rates: the steering rates the cobot holds over the step (NULL: the output's). */
int  cobot_controller_component_advance(CobotControllerComponent *c, double h,
                                        const double *applied_rates, CobotMessage *m);
/* 1 if the inputs were replaced by the predicted state, 0 if nothing to predict from,
 * -1 on an error (message in *m). */
int  cobot_controller_component_predict_inputs(CobotControllerComponent *c, CobotMessage *m);

#endif
