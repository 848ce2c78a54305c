/* native_core_harness.c - test-only entry points into the C runtime of native-core
 * (kinematics, controller, plant), called from Python with ctypes by
 * test_native_kinematics.py and test_native_controller.py. Objects are malloc'ed here and
 * released with h_free; messages go into a caller's buffer of COBOT_MESSAGE_SIZE bytes. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cobot_controller.h"
#include "cobot_kinematics.h"
#include "cobot_paths.h"
#include "cobot_plant.h"

int h_message_size(void) { return COBOT_MESSAGE_SIZE; }

void h_free(void *object) { free(object); }

void *h_kinematics_new(const double *parameters, CobotMessage *m)
{
    CobotKinematics *k = malloc(sizeof *k);
    if (k == NULL) return NULL;
    if (cobot_kinematics_init(k, parameters, m)) {
        free(k);
        return NULL;
    }
    return k;
}

/* T (n), then disagreement and margin into extra[2]. */
int h_task_tangent(const CobotKinematics *k, const double *R, const double *phi,
                   const double *reference, double *T, double *extra, CobotMessage *m)
{
    CobotTangent out;
    if (cobot_task_tangent(k, R, phi, reference, &out, m)) return 1;
    memcpy(T, out.T, sizeof(double) * k->n);
    extra[0] = out.disagreement;
    extra[1] = out.margin;
    return 0;
}

/* beta rate and unit tangent of CVT i */
double h_beta_rate(const CobotKinematics *k, int i, double phi) { return cobot_cvt_beta_rate(k, i, phi); }

void *h_path_new(const char *type, int n, const double *point, const double *direction,
                 const double *center, double radius, double rise, const double *axis1,
                 const double *axis2, const double *axis3, const double *waypoints, int count,
                 int closed, CobotMessage *m)
{
    CobotPathSpec spec;
    CobotPath *path = NULL;
    memset(&spec, 0, sizeof spec);
    spec.type = type;
    spec.dimension = n;
    spec.point = point;
    spec.direction = direction;
    spec.center = center;
    spec.radius = radius;
    spec.rise_per_radian = rise;
    spec.axis1 = axis1;
    spec.axis2 = axis2;
    spec.axis3 = axis3;
    spec.waypoints = waypoints;
    spec.waypoint_count = (size_t)count;
    spec.closed = closed;
    if (cobot_path_create(&spec, &path, m->text, sizeof m->text) != COBOT_PATH_OK) return NULL;
    return path;
}

void h_path_free(void *path) { cobot_path_free(path); }

int h_gains(const double *re, const double *im, double *gains, CobotMessage *m)
{
    return cobot_gains_from_poles(re, im, &gains[0], &gains[1], m);
}

/* A SteeringComponent (its steering law, path-following law) on kinematics k and path. */
/* integral: 0 the paper's loop (two poles), 1 the integral loop (three poles, state z) */
void *h_controller_new(const CobotKinematics *k, CobotPath *path, const double *re,
                       const double *im, int integral, double threshold, double agreement_gain,
                       double limit, int is_helix, const double *s_p0, const double *s_p_prime0,
                       CobotMessage *m)
{
    CobotPathController controller;
    CobotSteering steering;
    CobotControllerComponent *c;
    double k_i, k_p, k_d;
    if (integral) {
        if (cobot_integral_gains_from_poles(re, im, &k_i, &k_p, &k_d, m)
            || cobot_path_controller_init_integral(&controller, path, k_i, k_p, k_d, threshold, m)) {
            return NULL;
        }
    } else if (cobot_gains_from_poles(re, im, &k_p, &k_d, m)
               || cobot_path_controller_init(&controller, path, k_p, k_d, threshold, m)) {
        return NULL;
    }
    if (cobot_steering_init(&steering, k, &controller, agreement_gain, limit, m)) {
        return NULL;
    }
    c = malloc(sizeof *c);
    if (c == NULL) return NULL;
    cobot_controller_component_init(c, &steering, is_helix, s_p0, s_p_prime0);
    return c;
}

int h_controller_set_inputs(CobotControllerComponent *c, const double *R, const double *phi,
                            double s_dot, CobotMessage *m)
{
    return cobot_controller_component_set_inputs(c, R, phi, s_dot, m);
}

int h_controller_initialize(CobotControllerComponent *c, CobotMessage *m)
{
    return cobot_controller_component_initialize(c, m);
}

/* rates (p), T (n), kN (n), R_p (n), dR (n), then scalars[6] = s_p_ddot, margin,
 * limited, rate_limited, disagreement, s_p_prime_rate. */
int h_controller_output(CobotControllerComponent *c, double *rates, double *T, double *kN,
                        double *R_p, double *dR, double *scalars, CobotMessage *m)
{
    const CobotSteeringOutput *out;
    const int n = c->steering.kinematics->n, p = c->steering.kinematics->p;
    if (cobot_controller_component_output(c, &out, m)) return 1;
    memcpy(rates, out->steering_rates, sizeof(double) * p);
    memcpy(T, out->T, sizeof(double) * n);
    memcpy(kN, out->command.kN, sizeof(double) * n);
    memcpy(R_p, out->command.R_p, sizeof(double) * n);
    memcpy(dR, out->command.dR, sizeof(double) * n);
    scalars[0] = out->command.s_p_ddot;
    scalars[1] = out->command.margin;
    scalars[2] = out->command.limited;
    scalars[3] = out->rate_limited;
    scalars[4] = out->disagreement;
    scalars[5] = out->s_p_prime_rate;
    return 0;
}

int h_controller_advance(CobotControllerComponent *c, double h, const double *applied,
                         CobotMessage *m)
{
    return cobot_controller_component_advance(c, h, applied, m);
}

int h_controller_predict(CobotControllerComponent *c, CobotMessage *m)
{
    return cobot_controller_component_predict_inputs(c, m);
}

/* s_p, s_p', path distance */
void h_controller_state(CobotControllerComponent *c, double *values)
{
    values[0] = c->state.s_p;
    values[1] = c->state.s_p_prime;
    values[2] = cobot_controller_component_path_distance(c);
}

void *h_plant_new(const CobotKinematics *k, const double *R0, const double *phi0, int substeps,
                  CobotMessage *m)
{
    CobotPlantComponent *c = malloc(sizeof *c);
    if (c == NULL) return NULL;
    if (cobot_plant_component_init(c, k, R0, phi0, substeps, m)) {
        free(c);
        return NULL;
    }
    return c;
}

int h_plant_step(CobotPlantComponent *c, const double *rates, double s_dot, double h,
                 CobotMessage *m)
{
    return cobot_plant_component_set_inputs(c, rates, s_dot, m)
           || cobot_plant_component_advance(c, h, m);
}

/* R (n), phi (p), T (n), q (N), u (p), disagreement (1) */
void h_plant_state(const CobotPlantComponent *c, double *R, double *phi, double *T, double *q,
                   double *u, double *disagreement)
{
    const CobotKinematics *k = c->kinematics;
    memcpy(R, c->state.R, sizeof(double) * k->n);
    memcpy(phi, c->state.phi, sizeof(double) * k->p);
    memcpy(T, c->state.T, sizeof(double) * k->n);
    memcpy(q, c->state.q, sizeof(double) * k->N);
    memcpy(u, c->state.u, sizeof(double) * k->p);
    *disagreement = c->state.disagreement;
}

/* The closed loop of controller and plant components for `steps` steps of h at the
 * operator speeds speeds[step] (Gauss-Seidel: the controller reads the plant's state,
 * the plant holds the controller's rates). trace[step] = R (n), phi (p), s_p, s_p',
 * rates (p) after each step. Returns the step that failed + 1, or 0; *seconds gets the
 * wall time of the loop. */
/* sideslip (p, NULL: none): the plant runs on the realised angles (started at phi0 +
 * sideslip by the caller) and reports phi = realised - sideslip, which the controller
 * reads and the trace records (PlantDisturbance.reported; model_plant.c). */
int h_closed_loop(CobotControllerComponent *c, CobotPlantComponent *plant, int steps, double h,
                  const double *speeds, const double *sideslip, double *trace, double *seconds,
                  CobotMessage *m)
{
    const CobotKinematics *k = plant->kinematics;
    const int n = k->n, p = k->p, width = n + p + 2 + p;
    struct timespec start, end;
    double phi[COBOT_MAX_CVTS];
    int step, j;
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (step = 0; step < steps; step++) {
        const CobotSteeringOutput *out;
        double rates[COBOT_MAX_CVTS], *row = trace + (size_t)width * step;
        for (j = 0; j < p; j++) phi[j] = sideslip ? plant->state.phi[j] - sideslip[j] : plant->state.phi[j];
        if (cobot_controller_component_set_inputs(c, plant->state.R, phi, speeds[step], m)
            || cobot_controller_component_output(c, &out, m)) {
            return step + 1;
        }
        memcpy(rates, out->steering_rates, sizeof(double) * p);
        if (cobot_plant_component_set_inputs(plant, rates, speeds[step], m)
            || cobot_controller_component_advance(c, h, rates, m)
            || cobot_plant_component_advance(plant, h, m)) {
            return step + 1;
        }
        memcpy(row, plant->state.R, sizeof(double) * n);
        for (j = 0; j < p; j++) {
            row[n + j] = sideslip ? plant->state.phi[j] - sideslip[j] : plant->state.phi[j];
        }
        row[n + p] = c->state.s_p;
        row[n + p + 1] = c->state.s_p_prime;
        memcpy(row + n + p + 2, rates, sizeof(double) * p);
    }
    clock_gettime(CLOCK_MONOTONIC, &end);
    *seconds = (double)(end.tv_sec - start.tv_sec) + 1e-9 * (double)(end.tv_nsec - start.tv_nsec);
    return 0;
}

/* Wall time (s) of `count` controller evaluations (set inputs, output, advance) at the
 * component's current inputs, restoring its state after each: the cost of one step. */
double h_time_controller_step(CobotControllerComponent *c, int count)
{
    const CobotControllerState saved = c->state;
    struct timespec start, end;
    volatile double sink = 0.0;
    int i;
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (i = 0; i < count; i++) {
        const CobotSteeringOutput *out;
        c->state = saved;
        c->state.has_output = 0;
        if (cobot_controller_component_output(c, &out, NULL)) break;
        sink += out->steering_rates[0];
        cobot_controller_component_advance(c, 1e-3, NULL, NULL);
    }
    clock_gettime(CLOCK_MONOTONIC, &end);
    c->state = saved;
    (void)sink;
    return (double)(end.tv_sec - start.tv_sec) + 1e-9 * (double)(end.tv_nsec - start.tv_nsec);
}

/* Wall time (s) of `count` plant steps of h from the current state (restored after). */
double h_time_plant_step(CobotPlantComponent *c, int count, double h)
{
    const CobotPlantState saved = c->state;
    struct timespec start, end;
    int i;
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (i = 0; i < count; i++) {
        c->state = saved;
        if (cobot_plant_component_advance(c, h, NULL)) break;
    }
    clock_gettime(CLOCK_MONOTONIC, &end);
    c->state = saved;
    return (double)(end.tv_sec - start.tv_sec) + 1e-9 * (double)(end.tv_nsec - start.tv_nsec);
}
