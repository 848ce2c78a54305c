/* cobot_walls.h - free mode and virtual walls of the force-driven cobots, the
 * C mirror of core/kinematics.py (turning_rates), core/force.py (free_body_turn_rate),
 * core/walls.py (Wall, largest_curvature, trigger_distance, WallModes) and the walls
 * text grammar of core/parameters.py (parse_walls), operation for operation.
 *
 * Free mode: a = M^-1 (F - b v T), a_perp = a - (T.a) T; the commanded turn of T is
 * T'_cmd = a_perp / v for |v| >= v0, a_perp / (sigma v0) below (sigma = +1 for v >= 0,
 * -1 otherwise), mapped to steering rates by the turning-rate map
 *     phi_dot_i = [X x (s_dot h_i + J_i T_dot)] / (|X|^2 d beta_i/d phi_i),  X = J_i T.
 *
 * Walls (2-D task spaces): a path plus its free side; at the closest point s*,
 * d = sigma_w n_left(s*).(R - R_w(s*)) (> 0 free), n_in = sigma_w n_left(s*). Contact
 * begins at d <= d_trig = max(a_s/|p_fast|, (1 - c)/kappa_max) + |v| h_last a_s with
 * a_s = m.n_out (m = sigma T), c = sqrt(1 - a_s^2), kappa_max the largest curvature to
 * the free side under the steering-rate limit; it ends when n_in.F > F_release.
 *
 * C99, libc and libm only, no global state. Functions that can fail return 0 on success,
 * 1 with a message in *m otherwise.
 */
#ifndef COBOT_WALLS_H
#define COBOT_WALLS_H

#include <stddef.h>

#include "cobot_controller.h"
#include "cobot_kinematics.h"
#include "cobot_paths.h"

/* mode_active values (walls.MODE_PATH, MODE_FREE, MODE_CONTACT) */
enum { COBOT_MODE_PATH = 0, COBOT_MODE_FREE = 1, COBOT_MODE_CONTACT = 2 };

#define COBOT_MAX_WALLS 32
/* walls.CLEARANCE_TOLERANCE (m): the clearance filter holds h_k >= -delta */
#define COBOT_CLEARANCE_TOLERANCE 1e-5

/* parameters.WALLS_GRAMMAR, the grammar the messages about a walls text quote */
#define WALLS_TEXT_GRAMMAR "walls separated by '|', each 'line point X Y direction X Y free left|right', " \
    "'circle center X Y radius R [axis1 X Y] [axis2 X Y] free left|right' or " \
    "'spline waypoints X Y; X Y; ... [closed 0|1] free left|right'"

/* -- free mode ----------------------------------------------------------------------- */

/* CobotKinematics.turning_rates: steering rates (rad/s) that turn T at T_dot (1/s). */
void cobot_turning_rates(const CobotKinematics *k, const double *R, const double *T,
                         const double *T_dot, double s_dot, const double *phi, double *rates);

/* force.free_body_turn_rate: T_dot[n] (1/s) and a[n] = M^-1 (F - b v T). */
void cobot_free_body_turn_rate(int n, const double *T, double v, const double *F, const double *M,
                               double b, double v0, double *T_dot, double *a);

/* -- walls ------------------------------------------------------------------------------ */

/* One wall as its text gives it (parameters.parse_walls), before its path is built. */
typedef struct CobotWallSpec {
    char    type[8];                 /* "line", "circle", "spline" */
    double  point[2], direction[2];  /* line */
    double  center[2], radius;       /* circle */
    int     has_axis1, has_axis2;
    double  axis1[2], axis2[2];      /* circle (optional) */
    double *waypoints;               /* spline: waypoint_count x 2, row-major (owned) */
    size_t  waypoint_count;
    int     closed;                  /* spline */
    double  sigma;                   /* +1: free on the left, -1: on the right */
} CobotWallSpec;

/* parameters.parse_walls: the walls of a text (empty or blank: none) of `dimension`-
 * dimensional coordinates (2 for walls; the grammar takes any). On success *walls is a
 * malloc'ed array of *count specs (free with cobot_wall_specs_free). On failure the
 * message names the wall (1-based) and the field, and gives the grammar. */
int cobot_parse_walls(const char *text, int dimension, CobotWallSpec **walls, size_t *count,
                      char *message, size_t message_size);
void cobot_wall_specs_free(CobotWallSpec *walls, size_t count);

typedef struct CobotWall {
    CobotPath *path;     /* owned */
    double sigma;        /* +1 left, -1 right */
    int free_left;
    char type[8];
} CobotWall;

/* walls.Wall(spec, 2): the wall's path (make_path checks); free with cobot_wall_clear. */
int cobot_wall_init(CobotWall *wall, const CobotWallSpec *spec, char *message, size_t message_size);
void cobot_wall_clear(CobotWall *wall);

typedef struct CobotWallPoint {
    double distance;     /* d (m), > 0 in the free region */
    double s;            /* closest wall length s* (m) */
    double n_in[2];      /* inward normal */
    double point[2];     /* R_w(s*) */
    double curvature;    /* kappa_in = kN(s*).n_in (1/m), > 0 where the wall bends round the free side */
    double tangent[2];   /* t(s*) */
} CobotWallPoint;

/* Wall.locate */
void cobot_wall_locate(const CobotWall *wall, const double *R, CobotWallPoint *out);

/* walls.approach_sine, turn_direction, largest_curvature, trigger_distance */
double cobot_approach_sine(const double *T, double v, const double *n_in);
void   cobot_turn_direction(const double *T, const double *n_in, double *N);
double cobot_largest_curvature(const CobotKinematics *k, const double *R, const double *T,
                               const double *phi, double v, const double *n_in, double limit);
/* walls.largest_curvature_towards: kappa_max towards the unit vector N perpendicular to T. */
double cobot_largest_curvature_towards(const CobotKinematics *k, const double *R, const double *T,
                                       const double *phi, double v, const double *N, double limit);
/* walls.wall_normal_curvature, turn_side (secondary NULL: none), contact_turn, corner_turn */
double cobot_wall_normal_curvature(double distance, double slope, double kappa_in);
void   cobot_turn_side(const double *T, const double *primary, const double *secondary, double threshold,
                       double *N);
void   cobot_contact_turn(const CobotWallPoint *where, const double *T, double v, double k_p, double k_d,
                          double threshold, const double *N, double *T_dot, double *margin, int *limited);
void   cobot_corner_turn(const double *T, double v, const double *n_j, const double *n_k, double gain,
                         double *T_dot);
double cobot_trigger_distance(double a_s, double kappa_max, double p_fast, double v, double h_last);
/* walls.turn_distance: (1 - c)/kappa_max, 0 for kappa_max = inf, inf for 0 while approaching. */
double cobot_turn_distance(double a_s, double kappa_max);

/* walls.fastest_real_pole: p_fast of two real poles; complex ones are refused. */
int cobot_fastest_real_pole(const double re[2], const double im[2], double *p_fast, CobotMessage *m);

/* -- the mode-aware steering component (components.ModeSteeringComponent, modes "free"
 *    and "walls"; mode "path" is the CobotControllerComponent) ----------------------- */

/* The committed state of the mode machine (walls.WallModes). */
typedef struct CobotWallModesState {
    int mode;                /* COBOT_MODE_FREE or COBOT_MODE_CONTACT */
    int wall;                /* the wall in contact, -1 in free mode */
    int contact_count;
    double s_p, progress_ratio;   /* in contact: s* and T.t(s*) of the last decision */
    double h_last;           /* the last communication step (s), 0 before the first */
} CobotWallModesState;

/* What ModeSteeringComponent.output gives (ModeOutput with its ModeDecision). */
typedef struct CobotModeOutput {
    double steering_rates[COBOT_MAX_CVTS];
    double T[COBOT_MAX_TASK];
    int mode_active;         /* COBOT_MODE_FREE or COBOT_MODE_CONTACT */
    int wall;                /* -1 in free mode */
    double wall_distance;    /* d of the nearest wall (m); INFINITY without walls */
    int contact_count;
    int rate_limited;
    double disagreement;
    int has_command;         /* in contact: the wall law's command */
    CobotCommand command;
    double s_p_rate, s_p_prime_rate;
    /* the decision (walls mode) */
    int has_decision, entered, released;
    double s_p, progress_ratio;        /* in contact: the closest wall length s* and T.t(s*) */
    double contact_distance;           /* d of the wall in contact (m) */
    double contact_trigger;            /* its trigger distance (m) */
    int corner;                        /* the second wall of a corner no turn can round, -1: none */
    int guarded;                       /* the clearance filter raised the turn */
} CobotModeOutput;

/* Everything that changes over time, as plain values (copied as bytes for FMU states). */
typedef struct CobotModeState {
    double R[COBOT_MAX_TASK], phi[COBOT_MAX_CVTS], s_dot, force[COBOT_MAX_TASK];
    int has_T_reference;
    double T_reference[COBOT_MAX_TASK];
    CobotWallModesState walls;
    int has_prediction;
    double prediction_R[COBOT_MAX_TASK], prediction_phi[COBOT_MAX_CVTS], prediction_T[COBOT_MAX_TASK];
    double prediction_rates[COBOT_MAX_CVTS], prediction_s_dot, prediction_force[COBOT_MAX_TASK];
    double prediction_h;
    int has_output;
    CobotModeOutput output;
} CobotModeState;

typedef struct CobotModeComponent {
    const CobotKinematics *kinematics;   /* not owned */
    int walls_mode;                      /* 0: "free", 1: "walls" */
    /* FreeModeLaw */
    double M[COBOT_MAX_TASK], damping, caster_speed;
    CobotSteering finish;                /* kinematics, agreement gain and rate limit */
    /* WallModes */
    int wall_count;
    CobotWall *walls;                    /* not owned (wall_count of them) */
    double k_p, k_d;                     /* the wall law's outer-loop gains */
    double singularity_threshold;        /* the smallest eps it divides by */
    double clearance_rate;               /* gamma = 2 |p_fast| (1/m) of the clearance filter */
    double p_fast, release_force, steering_rate_limit;
    CobotModeState state;
} CobotModeComponent;

/* mode_steering: walls_mode 0 ("free") or 1 ("walls", walls[wall_count]); M the task
 * inertia diagonal; poles re/im, the singularity threshold, agreement gain and rate limit
 * (INFINITY: none) as for the path law. The messages are those of FreeModeLaw and
 * WallModes. */
int cobot_mode_component_init(CobotModeComponent *c, const CobotKinematics *k, int walls_mode,
                              const double *M, double damping, double caster_speed,
                              double agreement_gain, double steering_rate_limit,
                              CobotWall *walls, int wall_count, const double re[2],
                              const double im[2], double singularity_threshold,
                              double release_force, CobotMessage *m);
int cobot_mode_component_set_inputs(CobotModeComponent *c, const double *R, const double *phi,
                                    double s_dot, const double *force, CobotMessage *m);
/* initialize: R in the domain, strictly on the free side of every wall; T_reference. */
int cobot_mode_component_initialize(CobotModeComponent *c, CobotMessage *m);
int cobot_mode_component_output(CobotModeComponent *c, const CobotModeOutput **out, CobotMessage *m);
int cobot_mode_component_advance(CobotModeComponent *c, double h, const double *applied_rates,
                                 CobotMessage *m);
/* 1 if the inputs were replaced by the predicted state, 0 if nothing to predict from,
 * -1 on an error. */
int cobot_mode_component_predict_inputs(CobotModeComponent *c, CobotMessage *m);

#endif
