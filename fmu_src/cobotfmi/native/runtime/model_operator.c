/* model_operator.c - the Operator FMU's role model (model.h), the C mirror of
 * fmi/operator_slave.py OperatorSlave over components.OperatorComponent.
 *
 * Speed profiles (the speed-driven cobots): the human operator gives the path speed
 * s_dot(t) along the cobot's allowed direction (eq. 2, R_dot = T s_dot). Parameters:
 * profile ('constant', 'ramp', 'table'); speed (m/s, constant); ramp_low, ramp_high (m/s),
 * ramp_peak_time, ramp_end_time (s): the paper's Fig. 8 ramp; table_times (s),
 * table_speeds (m/s): number lists, piecewise linear, held beyond the ends. Output:
 * operator_speed (m/s) = s_dot(t) at the current communication point t.
 *
 * Force profiles (the force-driven cobots; cobot_force.h): profile 'force'
 * (force[1..6], constant), 'force_table' (table_times, table_forces: points text of
 * `dimension` coordinates, piecewise linear, held beyond the ends) or 'hand' (the
 * impedance hand_stiffness K_h, hand_damping B_h, hand_force_limit F_max pulling towards
 * the minimum-jerk target through hand_times/hand_waypoints; reads the inputs R[k] and
 * R_dot[k] of the cobot). Output: operator_force[k] = F_k(t) (N or N m) for k <=
 * dimension, 0 beyond; operator_speed is 0.
 *
 * State: whether the profile is built, and t.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_force.h"
#include "cobot_operator.h"
#include "cobot_parse.h"
#include "model.h"

#ifndef COBOT_ROLE_OPERATOR
#error "model_operator.c is the Operator role: config.h must define COBOT_ROLE_OPERATOR"
#endif

#define MESSAGE_SIZE 1024

/* What the parameters describe: a speed or a force profile. */
typedef struct {
    int               forced;   /* 1 for 'force', 'force_table', 'hand' */
    CobotSpeedProfile speed;    /* s_dot(t) when not forced */
    CobotForceProfile force;    /* F(t, R, R_dot) when forced */
} OperatorProfile;

typedef struct {
    OperatorProfile profile;
    int    built;               /* 0 until initialised (Python: component is None) */
    double time;                /* OperatorComponent.time (s) */
} OperatorModel;

static void profile_clear(OperatorProfile *profile)
{
    cobot_operator_clear(&profile->speed);
    cobot_force_clear(&profile->force);
    profile->forced = 0;
}

/* The serialised state: built (0 or 1) and time, as doubles. */
#define STATE_VALUES 2

void *model_instantiate(ModelInstance *mi)
{
    (void)mi;
    return calloc(1, sizeof(OperatorModel));
}

void model_free(ModelInstance *mi)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    if (m == NULL) return;
    profile_clear(&m->profile);
    free(m);
    mi->model = NULL;
}

void model_reset(ModelInstance *mi)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    if (m == NULL) return;
    profile_clear(&m->profile);
    m->built = 0;
    m->time = 0.0;
}

/* The table profile from the strings table_times and table_speeds (OperatorSlave._model). */
static CobotOperatorStatus table_profile(const ModelInstance *mi, CobotSpeedProfile *profile,
                                         char *message)
{
    double *times = NULL, *speeds = NULL;
    size_t time_count = 0, speed_count = 0;
    CobotOperatorStatus status = COBOT_OPERATOR_INVALID;
    CobotParseStatus parsed = cobot_parse_numbers(mi->strings[VI_table_times], "table_times",
                                                  &times, &time_count, message, MESSAGE_SIZE);
    if (parsed == COBOT_PARSE_OK)
        parsed = cobot_parse_numbers(mi->strings[VI_table_speeds], "table_speeds",
                                     &speeds, &speed_count, message, MESSAGE_SIZE);
    if (parsed == COBOT_PARSE_OK)
        status = cobot_operator_table(profile, times, time_count, speeds, speed_count,
                                      message, MESSAGE_SIZE);
    else if (parsed == COBOT_PARSE_NO_MEMORY)
        status = COBOT_OPERATOR_NO_MEMORY;
    free(times);
    free(speeds);
    return status;
}

/* A force profile's points text: parse_points with `dimension` coordinates. */
static CobotParseStatus points(const ModelInstance *mi, int index, int dimension, const char *what,
                               double **values, size_t *count, char *message)
{
    return cobot_parse_points(mi->strings[index], (size_t)dimension, what, values, count,
                              message, MESSAGE_SIZE);
}

/* The force profiles 'force_table' and 'hand' from their texts (OperatorSlave._model). */
static CobotForceStatus timed_force(const ModelInstance *mi, CobotForceProfile *force, int hand,
                                    int dimension, char *message)
{
    double *times = NULL, *values = NULL;
    size_t time_count = 0, value_count = 0;
    CobotForceStatus status = COBOT_FORCE_INVALID;
    CobotParseStatus parsed = cobot_parse_numbers(mi->strings[hand ? VI_hand_times : VI_table_times],
                                                  hand ? "hand_times" : "table_times",
                                                  &times, &time_count, message, MESSAGE_SIZE);
    if (parsed == COBOT_PARSE_OK)
        parsed = points(mi, hand ? VI_hand_waypoints : VI_table_forces, dimension,
                        hand ? "hand_waypoints" : "table_forces", &values, &value_count, message);
    if (parsed == COBOT_PARSE_OK && hand)
        status = cobot_force_hand(force, dimension, times, time_count, values, value_count,
                                  mi->reals[VI_hand_stiffness], mi->reals[VI_hand_damping],
                                  /* hand_force_limit 0 stands for no limit */
                                  mi->reals[VI_hand_force_limit] == 0.0 ? INFINITY
                                                                        : mi->reals[VI_hand_force_limit],
                                  message, MESSAGE_SIZE);
    else if (parsed == COBOT_PARSE_OK)
        status = cobot_force_table(force, dimension, times, time_count, values, value_count,
                                   message, MESSAGE_SIZE);
    else if (parsed == COBOT_PARSE_NO_MEMORY)
        status = COBOT_FORCE_NO_MEMORY;
    free(times);
    free(values);
    return status;
}

/* A force profile of the parameters, or 0 for a speed profile's name; -1 on failure. */
static int force_profile(const ModelInstance *mi, CobotForceProfile *force, char *message)
{
    const char *kind = mi->strings[VI_profile];
    const int dimension = mi->integers[VI_dimension];
    double F[COBOT_FORCE_MAX];
    int forced = strcmp(kind, "force") == 0 ? 1 : strcmp(kind, "force_table") == 0 ? 2
               : strcmp(kind, "hand") == 0 ? 3 : 0;
    if (!forced) return 0;
    if (dimension < 1 || dimension > COBOT_FORCE_MAX) {   /* parameters._force_operator_spec */
        cobot_write_message(message, MESSAGE_SIZE, "dimension = %d; expected an integer from 1 to %d "
                            "(the task-space dimension n)", dimension, COBOT_FORCE_MAX);
        return -1;
    }
    if (forced == 1) {
        int k;
        model_gather(mi, VI_force, COBOT_FORCE_MAX, F);
        for (k = dimension; k < COBOT_FORCE_MAX; k++) {
            if (F[k] != 0.0) {
                char list[512];
                cobot_format_double_list(list, sizeof list, F + dimension, (size_t)(COBOT_FORCE_MAX - dimension));
                cobot_write_message(message, MESSAGE_SIZE, "force: entries beyond dimension = %d must be "
                                    "0, got %s", dimension, list);
                return -1;
            }
        }
        return cobot_force_constant(force, dimension, F, message, MESSAGE_SIZE) == COBOT_FORCE_OK ? 1 : -1;
    }
    return timed_force(mi, force, forced == 3, dimension, message) == COBOT_FORCE_OK ? 1 : -1;
}

/* The profile the parameters describe (OperatorSlave._model); message on failure. */
static int parameter_profile(const ModelInstance *mi, OperatorProfile *profile, char *message)
{
    const char *kind = mi->strings[VI_profile];
    const double *r = mi->reals;
    const int forced = force_profile(mi, &profile->force, message);
    if (forced) {
        profile->forced = 1;
        return forced < 0;
    }
    if (strcmp(kind, "constant") == 0)
        return cobot_operator_constant(&profile->speed, r[VI_speed], message, MESSAGE_SIZE) != COBOT_OPERATOR_OK;
    if (strcmp(kind, "ramp") == 0)
        return cobot_operator_ramp(&profile->speed, r[VI_ramp_low], r[VI_ramp_high], r[VI_ramp_peak_time],
                                   r[VI_ramp_end_time], message, MESSAGE_SIZE) != COBOT_OPERATOR_OK;
    if (strcmp(kind, "table") == 0) return table_profile(mi, &profile->speed, message) != COBOT_OPERATOR_OK;
    {
        char quoted[MESSAGE_SIZE / 2];
        cobot_repr_string(quoted, sizeof quoted, kind);
        strcpy(message, "profile = ");
        strncat(message, quoted, MESSAGE_SIZE - 128);
        strcat(message, "; expected one of ['constant', 'ramp', 'table', 'force', 'force_table', 'hand']");
    }
    return 1;
}

/* parameter_profile into *profile, or MODEL_ERROR with "Operator: <what was wrong>"
 * in the log (profile then holds nothing to free). */
static ModelStatus logged_profile(ModelInstance *mi, OperatorProfile *profile)
{
    char message[MESSAGE_SIZE];
    memset(profile, 0, sizeof *profile);
    message[0] = '\0';
    if (parameter_profile(mi, profile, message)) {
        profile_clear(profile);
        model_log(mi, MODEL_ERROR, "Operator: %s", message);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

/* The outputs at time t: operator_speed, and operator_force[1..6] (F_k(t) for k <=
 * dimension from the inputs R, R_dot as they are, 0 beyond). */
static void write_outputs(ModelInstance *mi, const OperatorProfile *profile, double t)
{
    double F[COBOT_FORCE_MAX] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    mi->reals[VI_operator_speed] = profile->forced ? 0.0 : cobot_operator_speed(&profile->speed, t);
    if (profile->forced) {
        double R[COBOT_FORCE_MAX], R_dot[COBOT_FORCE_MAX];
        const int n = profile->force.dimension;
        model_gather(mi, VI_R, n, R);
        model_gather(mi, VI_R_dot, n, R_dot);
        cobot_force_evaluate(&profile->force, t, R, R_dot, F);
    }
    model_scatter(mi, VI_operator_force, COBOT_FORCE_MAX, F);
}

/* OperatorSlave._build: a new profile from the parameters; the old one is kept when
 * the parameters are bad (as Python keeps its component). Sets time and the output. */
static ModelStatus build(ModelInstance *mi, double time)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    OperatorProfile profile;
    if (logged_profile(mi, &profile) != MODEL_OK) return MODEL_ERROR;
    profile_clear(&m->profile);
    m->profile = profile;
    m->built = 1;
    m->time = time;
    write_outputs(mi, &m->profile, m->time);
    return MODEL_OK;
}

ModelStatus model_exit_initialization(ModelInstance *mi)
{
    return build(mi, mi->time);
}

/* Before initialisation is complete (a get in initialization mode), the outputs are those
 * at the start time from the parameters as they are, as OperatorSlave builds its profile
 * on entering initialization mode; bad parameters are an error then too. After it, the
 * outputs at the current time for the inputs as set (the hand reads R, R_dot). */
ModelStatus model_calculate_outputs(ModelInstance *mi)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    OperatorProfile profile;
    if (m->built) {
#ifdef COBOT_MODEL_EXCHANGE
        if (mi->model_exchange) m->time = mi->time;   /* the time the importer set */
#endif
        write_outputs(mi, &m->profile, m->time);
        return MODEL_OK;
    }
    if (logged_profile(mi, &profile) != MODEL_OK) return MODEL_ERROR;
    write_outputs(mi, &profile, mi->time);
    profile_clear(&profile);
    return MODEL_OK;
}

void model_real_read(ModelInstance *mi, int index)
{
    (void)mi;
    (void)index;  /* reading an output changes nothing here */
}

ModelStatus model_do_step(ModelInstance *mi, double t, double h)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "Operator: not initialised");
        return MODEL_ERROR;
    }
    m->time = t + h;  /* OperatorComponent.set_time(current_time + step_size) */
    write_outputs(mi, &m->profile, m->time);
    return MODEL_OK;
}

size_t model_state_size(const ModelInstance *mi)
{
    (void)mi;
    return STATE_VALUES * sizeof(double);
}

void model_state_write(const ModelInstance *mi, void *buffer)
{
    const OperatorModel *m = (const OperatorModel *)mi->model;
    double values[STATE_VALUES];
    values[0] = m->built ? 1.0 : 0.0;
    values[1] = m->time;
    memcpy(buffer, values, sizeof values);
}

ModelStatus model_state_read(ModelInstance *mi, const void *buffer, size_t size)
{
    double values[STATE_VALUES];
    if (size != sizeof values) {
        model_log(mi, MODEL_ERROR, "Operator: an FMU state of %lu bytes; expected %lu bytes",
                  (unsigned long)size, (unsigned long)sizeof values);
        return MODEL_ERROR;
    }
    memcpy(values, buffer, sizeof values);
    if (!(values[0] == 0.0 || values[0] == 1.0) || !isfinite(values[1])) {
        model_log(mi, MODEL_ERROR, "Operator: the FMU state is corrupt (expected a built flag of "
                  "0 or 1 and a finite time)");
        return MODEL_ERROR;
    }
    if (values[0] == 0.0) return MODEL_OK;  /* Python: time None leaves the instance as it is */
    return build(mi, values[1]);            /* from the restored parameters */
}


#ifdef COBOT_MODEL_EXCHANGE
/* ---------------------------------------------------------------------------------- */
/* Model exchange: outputs of time (and of the hand's inputs), time events             */
/* ---------------------------------------------------------------------------------- */
/* No continuous states and no event indicators: operator_speed and operator_force are
 * functions of the time the importer sets (and, for the hand, of the inputs R, R_dot).
 * The profiles are piecewise (linear tables, the ramp's corners, the hand's
 * minimum-jerk segments): each breakpoint is a time event, so that a variable-step
 * solver steps onto it instead of across a kink. */

#if COBOT_NUMBER_OF_STATES != 0
#error "the Operator has no continuous states"
#endif

void model_me_get_states(ModelInstance *mi, double *x) { (void)mi; (void)x; }
void model_me_set_states(ModelInstance *mi, const double *x) { (void)mi; (void)x; }
void model_me_nominals(ModelInstance *mi, double *nominals) { (void)mi; (void)nominals; }
ModelStatus model_me_derivatives(ModelInstance *mi, double *dx) { (void)mi; (void)dx; return MODEL_OK; }
ModelStatus model_me_event_indicators(ModelInstance *mi, double *z) { (void)mi; (void)z; return MODEL_OK; }

ModelStatus model_me_completed_step(ModelInstance *mi, int *enter_event_mode)
{
    (void)mi;
    *enter_event_mode = 0;
    return MODEL_OK;
}

/* The first breakpoint of the profile after t (s); 0 when there is none. */
static int next_breakpoint(const OperatorProfile *profile, double t, double *next)
{
    const double *times = profile->forced ? profile->force.times : profile->speed.times;
    const size_t count = profile->forced ? profile->force.count : profile->speed.count;
    size_t k;
    /* a breakpoint within the layer's time tolerance of t is the event being handled */
    const double tolerance = 1e-10 * (fabs(t) > 1.0 ? fabs(t) : 1.0);
    if (times == NULL) return 0;
    for (k = 0; k < count; k++) {
        if (times[k] > t + tolerance) {
            *next = times[k];
            return 1;
        }
    }
    return 0;
}

ModelStatus model_me_event_update(ModelInstance *mi, ModelEventInfo *info)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "Operator: not initialised");
        return MODEL_ERROR;
    }
    m->time = mi->time;
    info->values_of_states_changed = 0;
    info->terminate = 0;
    info->next_event_time_defined = next_breakpoint(&m->profile, mi->time, &info->next_event_time);
    write_outputs(mi, &m->profile, m->time);
    return MODEL_OK;
}
#endif
