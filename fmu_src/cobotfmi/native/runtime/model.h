/* model.h - contract between the generic FMI 2.0 layer (fmi2_functions.c, with
 * fmi2_model_exchange.h) and one role model (model_controller.c, model_plant.c or
 * model_operator.c). One model serves both kinds: co-simulation through model_do_step,
 * model exchange (where config.h defines COBOT_MODEL_EXCHANGE) through the model_me_*
 * functions below, as the Modelica Reference-FMUs' model.h serves both. */
#ifndef COBOT_MODEL_H
#define COBOT_MODEL_H

#include <stddef.h>
#include "config.h"

typedef enum { MODEL_OK = 0, MODEL_WARNING = 1, MODEL_DISCARD = 2, MODEL_ERROR = 3 } ModelStatus;

typedef struct ModelInstance {
    double *reals;        /* NUMBER_OF_REALS values, dense index VI_* (the layer owns them) */
    int    *integers;     /* NUMBER_OF_INTEGERS */
    int    *booleans;     /* NUMBER_OF_BOOLEANS, 0 or 1 */
    char  **strings;      /* NUMBER_OF_STRINGS, NUL-terminated UTF-8, never NULL */
    double  time;         /* current communication point (s) */
    void   *model;        /* the role model's own state (from model_instantiate) */
    int     outputs_dirty;/* the layer sets it when an input changed */
    void   *fmi;          /* private to the generic layer */
    int     model_exchange;/* 1: instantiated as a model-exchange FMU (the layer sets it) */
} ModelInstance;

/* Vectors among the dense Real values: values[k] = reals[indices[k]] and back, for the
 * VI_<vector> index arrays of config.h. */
static inline void model_gather(const ModelInstance *mi, const int *indices, int count, double *out)
{
    int k;
    for (k = 0; k < count; k++) out[k] = mi->reals[indices[k]];
}

static inline void model_scatter(ModelInstance *mi, const int *indices, int count, const double *values)
{
    int k;
    for (k = 0; k < count; k++) mi->reals[indices[k]] = values[k];
}

/* Implemented by the generic layer: log through the FMI logger (printf-style). */
void model_log(ModelInstance *mi, ModelStatus status, const char *format, ...);

/* For model_state_read: 1 when the model state has the expected size, else 0 after an
 * error message naming the model. */
static inline int model_state_fits(ModelInstance *mi, const char *model, size_t size, size_t expected)
{
    if (size == expected) return 1;
    model_log(mi, MODEL_ERROR, "%s: the FMU state has %lu bytes of model state; expected %lu",
              model, (unsigned long)size, (unsigned long)expected);
    return 0;
}

/* Implemented once per role. */
void       *model_instantiate(ModelInstance *mi);   /* zeroed role state; NULL when out of memory */
void        model_free(ModelInstance *mi);          /* release mi->model (may be NULL) */
void        model_reset(ModelInstance *mi);         /* back to just after model_instantiate (fmi2Reset);
                                                       the layer restores the start values */
ModelStatus model_exit_initialization(ModelInstance *mi);
            /* parameters and inputs are set: parse strings, build paths, set the initial
               state and every output; a bad parameter -> MODEL_ERROR, message names it */
ModelStatus model_calculate_outputs(ModelInstance *mi);
            /* inputs changed since outputs were last written: recompute every output
               (the layer calls it lazily, before a get, when outputs_dirty) */
void        model_real_read(ModelInstance *mi, int index);
            /* a master read the Real value at dense index ``index`` (fmi2GetReal, outputs
               up to date): the controller notes the steering rates it was given, which
               the cobot holds over the next step (ControllerSlave's _delivered) */
ModelStatus model_do_step(ModelInstance *mi, double t, double h);
            /* advance from t to t + h holding the inputs; write the outputs at t + h
               (the controller's Jacobi prediction, as the Python ControllerSlave does) */
size_t      model_state_size(const ModelInstance *mi);
void        model_state_write(const ModelInstance *mi, void *buffer);
ModelStatus model_state_read(ModelInstance *mi, const void *buffer, size_t size);
            /* the layer has already restored the variable values (parameters included);
               rebuild derived objects (paths) if needed; wrong size -> MODEL_ERROR */

#ifdef COBOT_MODEL_EXCHANGE
/* Model exchange (FMI 2.0, section 3). config.h gives COBOT_NUMBER_OF_STATES (nx) and
 * COBOT_NUMBER_OF_EVENT_INDICATORS (nz, may be 0; arrays are sized nz + 1).
 * mi->time is the time the importer set; the layer marks the outputs dirty whenever
 * time, states or inputs change, and model_calculate_outputs then computes them from
 * the continuous states (mi->model_exchange). */
typedef struct ModelEventInfo {
    int values_of_states_changed;   /* the event update changed x */
    int next_event_time_defined;
    double next_event_time;         /* s */
    int terminate;                  /* the model asks to end the simulation */
} ModelEventInfo;

void        model_me_get_states(ModelInstance *mi, double *x);
void        model_me_set_states(ModelInstance *mi, const double *x);
void        model_me_nominals(ModelInstance *mi, double *nominals);
ModelStatus model_me_derivatives(ModelInstance *mi, double *dx);
            /* dx/dt at mi->time, the states and the inputs as set; MODEL_ERROR with a
               message where the model equations have no value there */
ModelStatus model_me_event_indicators(ModelInstance *mi, double *z);
ModelStatus model_me_completed_step(ModelInstance *mi, int *enter_event_mode);
            /* an integrator step was accepted at mi->time: the model may note its state
               (a continuation reference) and ask for an event */
ModelStatus model_me_event_update(ModelInstance *mi, ModelEventInfo *info);
            /* event mode (the initial one after initialisation included): handle the
               event at mi->time, say when the next time event is; MODEL_ERROR when the
               event ends the model's validity (the CS model's error at the same place) */
#endif

#endif
