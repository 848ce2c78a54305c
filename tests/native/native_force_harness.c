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
