/* native_force_harness.c - test-only entry points into the force-driven parts of the C
 * runtime (issue 11: cobot_force.c, cobot_force_plant.c, cobot_walls.c), called from
 * Python with ctypes by test_native_force.py. Compiled together with
 * native_core_harness.c (kinematics handles, h_free). Objects are malloc'ed here;
 * messages go into a caller's buffer of COBOT_MESSAGE_SIZE bytes. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_force.h"
#include "cobot_force_plant.h"
#include "cobot_walls.h"

/* -- operator force profiles ------------------------------------------------------------ */

/* kind 0: constant force[dimension]; 1: table; 2: hand. NULL and the message on failure. */
void *h_force_new(int kind, int dimension, const double *force, const double *times, int time_count,
                  const double *values, int value_count, double stiffness, double damping,
                  double force_limit, char *message, int message_size)
{
    CobotForceProfile *profile = calloc(1, sizeof *profile);
    CobotForceStatus status;
    if (profile == NULL) return NULL;
    if (kind == 0)
        status = cobot_force_constant(profile, dimension, force, message, (size_t)message_size);
    else if (kind == 1)
        status = cobot_force_table(profile, dimension, times, (size_t)time_count, values,
                                   (size_t)value_count, message, (size_t)message_size);
    else
        status = cobot_force_hand(profile, dimension, times, (size_t)time_count, values,
                                  (size_t)value_count, stiffness, damping, force_limit, message,
                                  (size_t)message_size);
    if (status != COBOT_FORCE_OK) {
        cobot_force_clear(profile);
        free(profile);
        return NULL;
    }
    return profile;
}

void h_force_free(CobotForceProfile *profile)
{
    cobot_force_clear(profile);
    free(profile);
}

void h_force_evaluate(const CobotForceProfile *profile, double t, const double *R, const double *R_dot,
                      double *force)
{
    cobot_force_evaluate(profile, t, R, R_dot, force);
}

void h_force_target(const CobotForceProfile *profile, double t, double *x, double *x_dot)
{
    cobot_force_hand_target(profile, t, x, x_dot);
}

/* -- force-driven plant ------------------------------------------------------------------- */

void *h_force_plant_new(const CobotKinematics *k, const double *R0, const double *phi0, const double *M,
                        double damping, double v_start, int substeps, CobotMessage *m)
{
    CobotForcePlant *c = malloc(sizeof *c);
    if (c == NULL) return NULL;
    if (cobot_force_plant_init(c, k, R0, phi0, M, damping, v_start, substeps, m)) {
        free(c);
        return NULL;
    }
    return c;
}

int h_force_plant_step(CobotForcePlant *c, const double *rates, const double *F, double h, CobotMessage *m)
{
    return cobot_force_plant_set_inputs(c, rates, F, m) || cobot_force_plant_advance(c, h, m);
}

/* R, phi, T, R_dot, q, u, then [v, E, W, D, w, disagreement] into scalars[6]. */
void h_force_plant_state(const CobotForcePlant *c, double *R, double *phi, double *T, double *R_dot,
                         double *q, double *u, double *scalars)
{
    const CobotForcePlantState *s = &c->state;
    const CobotKinematics *k = c->base.kinematics;
    memcpy(R, s->base.R, sizeof(double) * k->n);
    memcpy(phi, s->base.phi, sizeof(double) * k->p);
    memcpy(T, s->base.T, sizeof(double) * k->n);
    memcpy(R_dot, s->R_dot, sizeof(double) * k->n);
    memcpy(q, s->base.q, sizeof(double) * k->N);
    memcpy(u, s->base.u, sizeof(double) * k->p);
    scalars[0] = s->v;
    scalars[1] = s->kinetic_energy;
    scalars[2] = s->W;
    scalars[3] = s->D;
    scalars[4] = s->w;
    scalars[5] = s->base.disagreement;
}

int h_force_substeps(double h, const double *rates, int p, double v, const double *F, const double *M,
                     int n, int least, CobotMessage *m)
{
    return cobot_force_substeps_for(h, rates, p, v, F, M, n, least, m);
}

/* -- free mode and walls ------------------------------------------------------------------ */

void h_turning_rates(const CobotKinematics *k, const double *R, const double *T, const double *T_dot,
                     double s_dot, const double *phi, double *rates)
{
    cobot_turning_rates(k, R, T, T_dot, s_dot, phi, rates);
}

void h_free_body(int n, const double *T, double v, const double *F, const double *M, double b,
                 double v0, double *T_dot, double *a)
{
    cobot_free_body_turn_rate(n, T, v, F, M, b, v0, T_dot, a);
}

/* The walls of a text as flat values: per wall [type (0 line, 1 circle, 2 spline), point[2],
 * direction[2], center[2], radius, has_axis1, axis1[2], has_axis2, axis2[2], closed, sigma,
 * waypoint_count, waypoints...]; returns the number of values (-1 and the message on a
 * parse error; -2 when out has fewer than `size` places). */
int h_parse_walls(const char *text, int dimension, double *out, int size, char *message, int message_size)
{
    CobotWallSpec *walls = NULL;
    size_t count = 0, k, j;
    int used = 0;
    if (cobot_parse_walls(text, dimension, &walls, &count, message, (size_t)message_size)) return -1;
    for (k = 0; k < count; k++) {
        const CobotWallSpec *w = walls + k;
        double head[19];
        head[0] = strcmp(w->type, "line") == 0 ? 0 : strcmp(w->type, "circle") == 0 ? 1 : 2;
        head[1] = w->point[0]; head[2] = w->point[1];
        head[3] = w->direction[0]; head[4] = w->direction[1];
        head[5] = w->center[0]; head[6] = w->center[1];
        head[7] = w->radius;
        head[8] = w->has_axis1; head[9] = w->axis1[0]; head[10] = w->axis1[1];
        head[11] = w->has_axis2; head[12] = w->axis2[0]; head[13] = w->axis2[1];
        head[14] = w->closed; head[15] = w->sigma; head[16] = (double)w->waypoint_count;
        if (used + 17 + (int)(2 * w->waypoint_count) > size) {
            cobot_wall_specs_free(walls, count);
            return -2;
        }
        memcpy(out + used, head, 17 * sizeof(double));
        used += 17;
        for (j = 0; j < 2 * w->waypoint_count; j++) out[used++] = w->waypoints[j];
    }
    cobot_wall_specs_free(walls, count);
    return used;
}

typedef struct {
    size_t count;
    CobotWall walls[COBOT_MAX_WALLS];
} HarnessWalls;

/* The walls of a text, built (NULL and the message on failure; *count walls). */
void *h_walls_new(const char *text, int *count, char *message, int message_size)
{
    CobotWallSpec *specs = NULL;
    size_t n = 0, k;
    HarnessWalls *walls;
    if (cobot_parse_walls(text, 2, &specs, &n, message, (size_t)message_size)) return NULL;
    walls = calloc(1, sizeof *walls);
    if (walls == NULL) {
        cobot_wall_specs_free(specs, n);
        return NULL;
    }
    for (k = 0; k < n; k++) {
        if (cobot_wall_init(walls->walls + k, specs + k, message, (size_t)message_size)) {
            size_t j;
            for (j = 0; j < k; j++) cobot_wall_clear(walls->walls + j);
            free(walls);
            cobot_wall_specs_free(specs, n);
            return NULL;
        }
    }
    walls->count = n;
    *count = (int)n;
    cobot_wall_specs_free(specs, n);
    return walls;
}

void h_walls_free(HarnessWalls *walls)
{
    size_t k;
    for (k = 0; k < walls->count; k++) cobot_wall_clear(walls->walls + k);
    free(walls);
}

/* [distance, s, n_in[2], point[2]] of wall j at R */
void h_wall_locate(HarnessWalls *walls, int j, const double *R, double *out)
{
    CobotWallPoint where;
    cobot_wall_locate(walls->walls + j, R, &where);
    out[0] = where.distance;
    out[1] = where.s;
    out[2] = where.n_in[0];
    out[3] = where.n_in[1];
    out[4] = where.point[0];
    out[5] = where.point[1];
}

double h_approach_sine(const double *T, double v, const double *n_in) { return cobot_approach_sine(T, v, n_in); }

void h_turn_direction(const double *T, const double *n_in, double *N) { cobot_turn_direction(T, n_in, N); }

double h_largest_curvature(const CobotKinematics *k, const double *R, const double *T, const double *phi,
                           double v, const double *n_in, double limit)
{
    return cobot_largest_curvature(k, R, T, phi, v, n_in, limit);
}

double h_trigger_distance(double a_s, double kappa_max, double p_fast, double v, double h_last)
{
    return cobot_trigger_distance(a_s, kappa_max, p_fast, v, h_last);
}

int h_fastest_real_pole(const double *re, const double *im, double *p_fast, CobotMessage *m)
{
    return cobot_fastest_real_pole(re, im, p_fast, m);
}
