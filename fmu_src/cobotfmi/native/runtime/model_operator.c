/* model_operator.c - the Operator FMU's role model (model.h), the C mirror of
 * fmi/operator_slave.py OperatorSlave over components.OperatorComponent.
 *
 * The human operator gives the path speed s_dot(t) along the cobot's allowed direction
 * (eq. 2, R_dot = T s_dot). Parameters: profile ('constant', 'ramp', 'table'); speed
 * (m/s, constant); ramp_low, ramp_high (m/s), ramp_peak_time, ramp_end_time (s): the
 * paper's Fig. 8 ramp; table_times (s), table_speeds (m/s): number lists, piecewise
 * linear, held beyond the ends. Output: operator_speed (m/s) = s_dot(t) at the current
 * communication point t. State: whether the profile is built, and t.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_operator.h"
#include "cobot_parse.h"
#include "model.h"

#ifndef COBOT_ROLE_OPERATOR
#error "model_operator.c is the Operator role: config.h must define COBOT_ROLE_OPERATOR"
#endif

#define MESSAGE_SIZE 1024

typedef struct {
    CobotSpeedProfile profile;  /* s_dot(t) */
    int    built;               /* 0 until initialised (Python: component is None) */
    double time;                /* OperatorComponent.time (s) */
} OperatorModel;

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
    cobot_operator_clear(&m->profile);
    free(m);
    mi->model = NULL;
}

void model_reset(ModelInstance *mi)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    if (m == NULL) return;
    cobot_operator_clear(&m->profile);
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

/* The profile the parameters describe (OperatorSlave._model); message on failure. */
static CobotOperatorStatus parameter_profile(const ModelInstance *mi, CobotSpeedProfile *profile,
                                             char *message)
{
    const char *kind = mi->strings[VI_profile];
    const double *r = mi->reals;
    if (strcmp(kind, "constant") == 0)
        return cobot_operator_constant(profile, r[VI_speed], message, MESSAGE_SIZE);
    if (strcmp(kind, "ramp") == 0)
        return cobot_operator_ramp(profile, r[VI_ramp_low], r[VI_ramp_high], r[VI_ramp_peak_time],
                                   r[VI_ramp_end_time], message, MESSAGE_SIZE);
    if (strcmp(kind, "table") == 0) return table_profile(mi, profile, message);
    {
        char quoted[MESSAGE_SIZE / 2];
        cobot_repr_string(quoted, sizeof quoted, kind);
        strcpy(message, "profile = ");
        strncat(message, quoted, MESSAGE_SIZE - 64);
        strcat(message, "; expected one of ['constant', 'ramp', 'table']");
    }
    return COBOT_OPERATOR_INVALID;
}

/* parameter_profile into *profile, or MODEL_ERROR with "Operator: <what was wrong>"
 * in the log (profile then holds nothing to free). */
static ModelStatus logged_profile(ModelInstance *mi, CobotSpeedProfile *profile)
{
    char message[MESSAGE_SIZE];
    memset(profile, 0, sizeof *profile);
    message[0] = '\0';
    if (parameter_profile(mi, profile, message) != COBOT_OPERATOR_OK) {
        cobot_operator_clear(profile);
        model_log(mi, MODEL_ERROR, "Operator: %s", message);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

/* OperatorSlave._build: a new profile from the parameters; the old one is kept when
 * the parameters are bad (as Python keeps its component). Sets time and the output. */
static ModelStatus build(ModelInstance *mi, double time)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    CobotSpeedProfile profile;
    if (logged_profile(mi, &profile) != MODEL_OK) return MODEL_ERROR;
    cobot_operator_clear(&m->profile);
    m->profile = profile;
    m->built = 1;
    m->time = time;
    mi->reals[VI_operator_speed] = cobot_operator_speed(&m->profile, m->time);
    return MODEL_OK;
}

ModelStatus model_exit_initialization(ModelInstance *mi)
{
    return build(mi, mi->time);
}

/* Before initialisation is complete (a get in initialization mode), the output is
 * s_dot(start time) from the parameters as they are, as OperatorSlave builds its profile
 * on entering initialization mode; bad parameters are an error then too. */
ModelStatus model_calculate_outputs(ModelInstance *mi)
{
    OperatorModel *m = (OperatorModel *)mi->model;
    CobotSpeedProfile profile;
    if (m->built) {
        mi->reals[VI_operator_speed] = cobot_operator_speed(&m->profile, m->time);
        return MODEL_OK;
    }
    if (logged_profile(mi, &profile) != MODEL_OK) return MODEL_ERROR;
    mi->reals[VI_operator_speed] = cobot_operator_speed(&profile, mi->time);
    cobot_operator_clear(&profile);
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
    mi->reals[VI_operator_speed] = cobot_operator_speed(&m->profile, m->time);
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
