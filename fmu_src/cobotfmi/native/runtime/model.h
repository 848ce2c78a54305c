/* model.h - contract between the generic FMI 2.0 layer (fmi2_functions.c) and one role
 * model (model_controller.c, model_plant.c or model_operator.c). */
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
} ModelInstance;

/* Implemented by the generic layer: log through the FMI logger (printf-style). */
void model_log(ModelInstance *mi, ModelStatus status, const char *format, ...);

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

#endif
