/* fmi2_functions.c - the generic FMI 2.0 co-simulation API over model.h, for every
 * cobotfmi native FMU (after the Modelica Reference-FMUs, src/fmi2Functions.c).
 *
 * The layer owns the variable values (ModelInstance.reals/integers/booleans/strings)
 * and checks everything a master can get wrong before the role model sees it: the call
 * sequence for the instance's phase, value references, causality/variability rules of
 * the setters, NaN/inf and [min, max] of every Real set, min/max of Integers, the
 * communication point and step of fmi2DoStep.  Every refused call returns fmi2Error and
 * logs a message that names the function and, for values, the variable.
 *
 * Error handling (FMI 2.0.4, section 2.1.3).  A value refused by a setter is not
 * stored: the instance is left exactly as it was, so a master that sets a valid value
 * next can go on (the refused call still returns fmi2Error).  An error found by the
 * role model (fmi2ExitInitializationMode, fmi2DoStep, or computing outputs) puts the
 * instance into the error phase: from there only the getters (for diagnosis),
 * fmi2SetFMUstate (back to a state saved before the error), fmi2Reset and
 * fmi2FreeInstance are allowed.  A step the model discards leaves it in the
 * step-failed phase (fmi2Terminated status true).
 *
 * FMU state: the phase, time, every variable value and the role model's own state
 * (model_state_*); serialised as a versioned, GUID-tagged, checksummed byte string.
 *
 * Only libc and libm; no global mutable state; memory from calloc/free (the FMU
 * declares canNotUseMemoryManagementFunctions).  Generated per FMU: config.h (the
 * contract in docs/native.md) and model_variables.h (the variable table).
 */

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

/* ---------------------------------------------------------------------------------- */
/* Variable table                                                                      */
/* ---------------------------------------------------------------------------------- */

typedef enum { CV_REAL, CV_INTEGER, CV_BOOLEAN, CV_STRING } CobotVariableType;
typedef enum { CV_PARAMETER, CV_CALCULATED_PARAMETER, CV_INPUT, CV_OUTPUT, CV_LOCAL,
               CV_INDEPENDENT } CobotCausality;
typedef enum { CV_CONSTANT, CV_FIXED, CV_TUNABLE, CV_DISCRETE, CV_CONTINUOUS } CobotVariability;
typedef enum { CV_EXACT, CV_APPROX, CV_CALCULATED, CV_NO_INITIAL } CobotInitial;

typedef struct {
    const char *name;
    CobotVariableType type;
    int index;                  /* dense index within its type's array */
    CobotCausality causality;
    CobotVariability variability;
    CobotInitial initial;
    int has_min, has_max;
    double min, max;            /* Real and Integer */
    const char *unit;           /* Real: its unit, else "" */
} CobotVariable;

#include "model_variables.h"   /* NUMBER_OF_VARIABLES, COBOT_VARIABLES[vr], *_START[] */

#define STR_(x) #x
#define STR(x) STR_(x)

#define STATE_MAGIC 0x43424653u          /* "CBFS": an fmi2FMUstate of this layer */
#define SERIAL_MAGIC "COBOTFMU"          /* 8 bytes heading every serialised state */
#define SERIAL_VERSION 1u
#define TIME_EPSILON 1e-10

/* ---------------------------------------------------------------------------------- */
/* Phases and the functions allowed in them (FMI 2.0 co-simulation state machine)      */
/* ---------------------------------------------------------------------------------- */

typedef enum {
    PHASE_INSTANTIATED = 1 << 0,
    PHASE_INITIALIZATION = 1 << 1,
    PHASE_STEP_COMPLETE = 1 << 2,
    PHASE_STEP_FAILED = 1 << 3,
    PHASE_TERMINATED = 1 << 4,
    PHASE_ERROR = 1 << 5,
    PHASE_EVENT_MODE = 1 << 6,          /* model exchange (fmi2_model_exchange.h) */
    PHASE_CONTINUOUS_TIME = 1 << 7      /* model exchange */
} Phase;

/* the phases of a model-exchange instance after initialisation, where the co-simulation
 * one is in 'step complete' */
#define ME_RUNNING (PHASE_EVENT_MODE | PHASE_CONTINUOUS_TIME)
#define ANY_PHASE (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | \
                   PHASE_STEP_FAILED | PHASE_TERMINATED | PHASE_ERROR | ME_RUNNING)
#define MASK_SetDebugLogging ANY_PHASE
#define MASK_SetupExperiment PHASE_INSTANTIATED
#define MASK_EnterInitializationMode PHASE_INSTANTIATED
#define MASK_ExitInitializationMode PHASE_INITIALIZATION
#define MASK_Terminate (PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | ME_RUNNING)
#define MASK_Reset ANY_PHASE
#define MASK_Get (PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | \
                  PHASE_TERMINATED | PHASE_ERROR | ME_RUNNING)
#define MASK_Set (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | ME_RUNNING)
#define MASK_GetFMUstate (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | \
                          PHASE_STEP_FAILED | PHASE_TERMINATED | ME_RUNNING)
#define MASK_SetFMUstate ANY_PHASE
#define MASK_FreeFMUstate ANY_PHASE
#define MASK_Serialize ANY_PHASE
#define MASK_DoStep PHASE_STEP_COMPLETE
#define MASK_GetStatus (PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED | PHASE_ERROR)
#define MASK_InputDerivatives (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE)
#define MASK_OutputDerivatives (PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED | PHASE_ERROR)

static const char *phase_name(int phase) {
    switch (phase) {
    case PHASE_INSTANTIATED: return "instantiated";
    case PHASE_INITIALIZATION: return "initialization mode";
    case PHASE_STEP_COMPLETE: return "step complete";
    case PHASE_STEP_FAILED: return "step failed";
    case PHASE_TERMINATED: return "terminated";
    case PHASE_ERROR: return "error";
    case PHASE_EVENT_MODE: return "event mode";
    case PHASE_CONTINUOUS_TIME: return "continuous-time mode";
    default: return "unknown";
    }
}

/* The log categories of the pythonfmu FMUs, in their order. */
static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};
#define N_CATEGORIES 5

typedef struct {
    char *instance_name;
    fmi2ComponentEnvironment environment;
    fmi2CallbackLogger logger;
    int logging_on;
    unsigned categories;        /* bit i: CATEGORIES[i] enabled */
    int phase;
    double start_time;
    double stop_time;
    int stop_time_defined;
    int model_terminated;       /* the model discarded a step: fmi2Terminated status */
    int model_exchange;         /* instantiated as fmi2ModelExchange */
    char message[1024];
    char escaped[2100];
} Layer;

typedef struct {
    unsigned magic;
    const void *owner;          /* &state_owner of the library that made it (see as_state) */
    int phase;
    double time;
    double start_time, stop_time;
    int stop_time_defined, model_terminated, outputs_dirty;
    double reals[NUMBER_OF_REALS + 1];
    int integers[NUMBER_OF_INTEGERS + 1];
    int booleans[NUMBER_OF_BOOLEANS + 1];
    char *strings[NUMBER_OF_STRINGS + 1];
    size_t model_size;
    void *model_bytes;
} FmuState;

static Layer *layer_of(const ModelInstance *mi) { return (Layer *)mi->fmi; }

/* ---------------------------------------------------------------------------------- */
/* Logging                                                                             */
/* ---------------------------------------------------------------------------------- */

static int category_of(ModelStatus status) {
    switch (status) {
    case MODEL_WARNING: return 0;
    case MODEL_DISCARD: return 1;
    case MODEL_ERROR: return 2;
    default: return 4;
    }
}

static void log_message(const char *instance_name, fmi2CallbackLogger logger,
                        fmi2ComponentEnvironment environment, ModelStatus status,
                        const char *category, const char *text, char *escaped, size_t capacity) {
    /* The FMI 2.0 logger's message is a printf format: pass the text with '%' doubled. */
    size_t j = 0;
    for (size_t i = 0; text[i] != '\0' && j + 2 < capacity; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    logger(environment, instance_name, (fmi2Status)status, category, escaped);
}

static void vlog(ModelInstance *mi, ModelStatus status, const char *format, va_list args) {
    Layer *L = layer_of(mi);
    int category;
    if (L == NULL || L->logger == NULL) return;
    category = category_of(status);
    /* errors, discards and warnings are always delivered; the rest only when asked for */
    if (status == MODEL_OK && !(L->logging_on && (L->categories & (1u << category)))) return;
    vsnprintf(L->message, sizeof L->message, format, args);
    log_message(L->instance_name, L->logger, L->environment, status, CATEGORIES[category],
                L->message, L->escaped, sizeof L->escaped);
}

void model_log(ModelInstance *mi, ModelStatus status, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(mi, status, format, args);
    va_end(args);
}

/* fmi2Error with a message; used for every refused call. */
static fmi2Status refuse(ModelInstance *mi, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(mi, MODEL_ERROR, format, args);
    va_end(args);
    return fmi2Error;
}

static int allowed(ModelInstance *mi, int mask, const char *function) {
    Layer *L = layer_of(mi);
    if (L->phase & mask) return 1;
    model_log(mi, MODEL_ERROR, "%s must not be called in phase '%s'%s", function,
              phase_name(L->phase),
              L->phase == PHASE_ERROR ? " (after an error only the getters, fmi2SetFMUstate, "
                                        "fmi2Reset and fmi2FreeInstance are allowed)" : "");
    return 0;
}

#define BEGIN(function, mask)                                                   \
    ModelInstance *mi = (ModelInstance *)c;                                     \
    if (mi == NULL) return fmi2Error;                                           \
    if (!allowed(mi, (mask), (function))) return fmi2Error

/* A status from the role model: error -> the error phase. */
static fmi2Status from_model(ModelInstance *mi, ModelStatus status) {
    if (status == MODEL_ERROR) layer_of(mi)->phase = PHASE_ERROR;
    return (fmi2Status)status;
}

/* ---------------------------------------------------------------------------------- */
/* Values                                                                              */
/* ---------------------------------------------------------------------------------- */

static char *copy_string(const char *text) {
    size_t n = strlen(text) + 1;
    char *copy = (char *)malloc(n);
    if (copy != NULL) memcpy(copy, text, n);
    return copy;
}

static void free_strings(char **strings) {
    for (int i = 0; i < NUMBER_OF_STRINGS; i++) {
        free(strings[i]);
        strings[i] = NULL;
    }
}

/* Start values into every variable; 0 when out of memory. */
static int restore_start_values(ModelInstance *mi) {
    memcpy(mi->reals, REAL_START, sizeof(double) * (NUMBER_OF_REALS + 1));
    memcpy(mi->integers, INTEGER_START, sizeof(int) * (NUMBER_OF_INTEGERS + 1));
    memcpy(mi->booleans, BOOLEAN_START, sizeof(int) * (NUMBER_OF_BOOLEANS + 1));
    for (int i = 0; i < NUMBER_OF_STRINGS; i++) {
        char *copy = copy_string(STRING_START[i]);
        if (copy == NULL) return 0;
        free(mi->strings[i]);
        mi->strings[i] = copy;
    }
    return 1;
}

static const char *type_name(CobotVariableType type) {
    static const char *const names[] = {"Real", "Integer", "Boolean", "String"};
    return names[type];
}

/* The variable of a value reference of the expected type, or NULL after logging why. */
static const CobotVariable *variable(ModelInstance *mi, fmi2ValueReference vr,
                                     CobotVariableType type, const char *function) {
    const CobotVariable *v;
    if (vr >= NUMBER_OF_VARIABLES) {
        model_log(mi, MODEL_ERROR, "%s: unknown value reference %u (valid: 0..%d)", function,
                  (unsigned)vr, NUMBER_OF_VARIABLES - 1);
        return NULL;
    }
    v = &COBOT_VARIABLES[vr];
    if (v->type != type) {
        model_log(mi, MODEL_ERROR, "%s: value reference %u is '%s', a %s variable, not a %s",
                  function, (unsigned)vr, v->name, type_name(v->type), type_name(type));
        return NULL;
    }
    return v;
}

/* FMI 2.0 co-simulation, table of section 4.2.4: which variables a setter may change. */
static int settable(ModelInstance *mi, const CobotVariable *v, const char *function) {
    int phase = layer_of(mi)->phase;
    if (v->causality == CV_INPUT && v->variability != CV_CONSTANT) return 1;
    if (phase == PHASE_STEP_COMPLETE || (phase & ME_RUNNING)) {
        if (v->causality == CV_PARAMETER && v->variability == CV_TUNABLE
            && phase != PHASE_CONTINUOUS_TIME) return 1;
        model_log(mi, MODEL_ERROR, "%s: '%s' (causality %s, variability %s) cannot be set in "
                  "phase '%s': only inputs and tunable parameters can; value ignored", function,
                  v->name, v->causality == CV_PARAMETER ? "parameter" : "output or local",
                  v->variability == CV_FIXED ? "fixed" : "not tunable", phase_name(phase));
        return 0;
    }
    if (v->variability != CV_CONSTANT && (v->initial == CV_EXACT || v->initial == CV_APPROX)) return 1;
    model_log(mi, MODEL_ERROR, "%s: '%s' is %s and cannot be set; value ignored", function, v->name,
              v->causality == CV_OUTPUT ? "an output" : "calculated by the FMU");
    return 0;
}

/* The shortest of %.15g, %.16g, %.17g that reads back as ``value`` (Python's repr). */
static void format_double(char *out, size_t size, double value) {
    for (int digits = 15; digits <= 17; digits++) {
        snprintf(out, size, "%.*g", digits, value);
        if (strtod(out, NULL) == value) return;
    }
}

static void format_bound(char *out, size_t size, int has, double value, int low) {
    if (has) format_double(out, size, value);
    else snprintf(out, size, "%s", low ? "-inf" : "+inf");
}

static int check_real(ModelInstance *mi, const CobotVariable *v, double value, const char *function) {
    char low[32], high[32], text[32];
    if (!isfinite(value)) {
        model_log(mi, MODEL_ERROR, "%s: '%s' = %g is not a finite number; value ignored", function,
                  v->name, value);
        return 0;
    }
    if ((v->has_min && value < v->min) || (v->has_max && value > v->max)) {
        format_bound(low, sizeof low, v->has_min, v->min, 1);
        format_bound(high, sizeof high, v->has_max, v->max, 0);
        format_double(text, sizeof text, value);
        model_log(mi, MODEL_ERROR, "%s: '%s' = %s is outside [min, max] = [%s, %s] %s; value "
                  "ignored", function, v->name, text, low, high, v->unit);
        return 0;
    }
    return 1;
}

static int check_integer(ModelInstance *mi, const CobotVariable *v, int value, const char *function) {
    char low[32], high[32];
    if ((v->has_min && value < v->min) || (v->has_max && value > v->max)) {
        format_bound(low, sizeof low, v->has_min, v->min, 1);
        format_bound(high, sizeof high, v->has_max, v->max, 0);
        model_log(mi, MODEL_ERROR, "%s: '%s' = %d is outside [min, max] = [%s, %s]; value ignored",
                  function, v->name, value, low, high);
        return 0;
    }
    return 1;
}

/* Before a getter: recompute the outputs if an input changed since they were written. */
static fmi2Status refresh_outputs(ModelInstance *mi) {
    Layer *L = layer_of(mi);
    ModelStatus status;
    if (!mi->outputs_dirty || !(L->phase & (PHASE_INITIALIZATION | PHASE_STEP_COMPLETE |
                                            PHASE_STEP_FAILED | PHASE_TERMINATED | ME_RUNNING))) {
        return fmi2OK;
    }
    status = model_calculate_outputs(mi);
    if (status == MODEL_ERROR) return from_model(mi, status);
    mi->outputs_dirty = 0;
    return (fmi2Status)status;
}

/* ---------------------------------------------------------------------------------- */
/* Inquire and life cycle                                                              */
/* ---------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", MASK_SetDebugLogging);
    Layer *L = layer_of(mi);
    unsigned selected = 0;
    if (nCategories > 0 && categories == NULL)
        return refuse(mi, "fmi2SetDebugLogging: categories is NULL but nCategories = %u",
                      (unsigned)nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        int k;
        for (k = 0; k < N_CATEGORIES; k++) {
            if (categories[i] != NULL && strcmp(categories[i], CATEGORIES[k]) == 0) break;
        }
        if (k == N_CATEGORIES)
            return refuse(mi, "fmi2SetDebugLogging: unknown log category '%s' (expected "
                          "logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal or "
                          "logAll)", categories[i] ? categories[i] : "(null)");
        selected |= 1u << k;
    }
    L->logging_on = loggingOn ? 1 : 0;
    L->categories = nCategories == 0 ? (1u << N_CATEGORIES) - 1u : selected;
    if (selected & (1u << 4)) L->categories = (1u << N_CATEGORIES) - 1u;
    return fmi2OK;
}

static void free_instance(ModelInstance *mi) {
    Layer *L;
    if (mi == NULL) return;
    L = layer_of(mi);
    model_free(mi);
    if (mi->strings != NULL) {
        free_strings(mi->strings);
        free(mi->strings);
    }
    free(mi->reals);
    free(mi->integers);
    free(mi->booleans);
    if (L != NULL) free(L->instance_name);
    free(L);
    free(mi);
}

static void early_log(fmi2String name, const fmi2CallbackFunctions *functions, const char *format, ...) {
    char text[512], escaped[1100];
    va_list args;
    if (functions == NULL || functions->logger == NULL) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    log_message(name ? name : "?", functions->logger, functions->componentEnvironment,
                MODEL_ERROR, "logStatusError", text, escaped, sizeof escaped);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    ModelInstance *mi;
    Layer *L;
    (void)fmuResourceLocation; /* any URI, or NULL: this FMU reads no resources */
    (void)visible;
    if (functions == NULL) return NULL;
    if (instanceName == NULL) {
        early_log(NULL, functions, "fmi2Instantiate: instanceName is NULL; expected a string");
        return NULL;
    }
#ifdef COBOT_MODEL_EXCHANGE
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        early_log(instanceName, functions, "fmi2Instantiate: fmuType must be fmi2ModelExchange = 0 "
                  "or fmi2CoSimulation = 1, got %d", (int)fmuType);
        return NULL;
    }
#else
    if (fmuType != fmi2CoSimulation) {
        early_log(instanceName, functions, "fmi2Instantiate: %s supports co-simulation only "
                  "(fmuType must be fmi2CoSimulation = 1, got %d)", STR(MODEL_IDENTIFIER), (int)fmuType);
        return NULL;
    }
#endif
    if (fmuGUID == NULL || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        early_log(instanceName, functions, "fmi2Instantiate: GUID %s does not match this FMU's %s "
                  "(is the modelDescription.xml from another FMU?)",
                  fmuGUID ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    mi = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    L = (Layer *)calloc(1, sizeof(Layer));
    if (mi == NULL || L == NULL) {
        free(mi);
        free(L);
        early_log(instanceName, functions, "fmi2Instantiate: out of memory");
        return NULL;
    }
    mi->fmi = L;
    L->logger = functions->logger;
    L->environment = functions->componentEnvironment;
    L->logging_on = loggingOn ? 1 : 0;
    L->categories = (1u << N_CATEGORIES) - 1u;
    L->phase = PHASE_INSTANTIATED;
    L->model_exchange = fmuType == fmi2ModelExchange;
    mi->model_exchange = L->model_exchange;
    L->instance_name = copy_string(instanceName);
    mi->reals = (double *)calloc(NUMBER_OF_REALS + 1, sizeof(double));
    mi->integers = (int *)calloc(NUMBER_OF_INTEGERS + 1, sizeof(int));
    mi->booleans = (int *)calloc(NUMBER_OF_BOOLEANS + 1, sizeof(int));
    mi->strings = (char **)calloc(NUMBER_OF_STRINGS + 1, sizeof(char *));
    if (L->instance_name == NULL || mi->reals == NULL || mi->integers == NULL ||
        mi->booleans == NULL || mi->strings == NULL || !restore_start_values(mi)) {
        free_instance(mi);
        early_log(instanceName, functions, "fmi2Instantiate: out of memory");
        return NULL;
    }
    mi->model = model_instantiate(mi);
    if (mi->model == NULL) {
        free_instance(mi);
        early_log(instanceName, functions, "fmi2Instantiate: out of memory for the model");
        return NULL;
    }
    mi->outputs_dirty = 1;
    return mi;
}

void fmi2FreeInstance(fmi2Component c) {
    free_instance((ModelInstance *)c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", MASK_SetupExperiment);
    Layer *L = layer_of(mi);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime))
        return refuse(mi, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return refuse(mi, "fmi2SetupExperiment: stopTime = %.17g is before startTime = %.17g",
                      stopTime, startTime);
    L->start_time = startTime;
    L->stop_time = stopTime;
    L->stop_time_defined = stopTimeDefined ? 1 : 0;
    mi->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN("fmi2EnterInitializationMode", MASK_EnterInitializationMode);
    layer_of(mi)->phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN("fmi2ExitInitializationMode", MASK_ExitInitializationMode);
    ModelStatus status = model_exit_initialization(mi);
    if (status == MODEL_ERROR || status == MODEL_DISCARD) {
        layer_of(mi)->phase = PHASE_ERROR;
        return fmi2Error;
    }
    layer_of(mi)->phase = layer_of(mi)->model_exchange ? PHASE_EVENT_MODE : PHASE_STEP_COMPLETE;
    mi->outputs_dirty = 0;
    return (fmi2Status)status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN("fmi2Terminate", MASK_Terminate);
    layer_of(mi)->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN("fmi2Reset", MASK_Reset);
    Layer *L = layer_of(mi);
    model_reset(mi);
    if (!restore_start_values(mi)) {
        L->phase = PHASE_ERROR;
        return refuse(mi, "fmi2Reset: out of memory");
    }
    L->phase = PHASE_INSTANTIATED;
    L->start_time = 0.0;
    L->stop_time_defined = 0;
    L->model_terminated = 0;
    mi->time = 0.0;
    mi->outputs_dirty = 1;
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------- */
/* Getters and setters                                                                 */
/* ---------------------------------------------------------------------------------- */

#define CHECK_ARRAYS(function)                                                      \
    if (nvr == 0) return fmi2OK;                                                    \
    if (vr == NULL || value == NULL)                                                \
        return refuse(mi, "%s: vr or value is NULL with nvr = %u", (function), (unsigned)nvr)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN("fmi2GetReal", MASK_Get);
    CHECK_ARRAYS("fmi2GetReal");
    fmi2Status status = refresh_outputs(mi);
    if (status == fmi2Error) return status;
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v = variable(mi, vr[i], CV_REAL, "fmi2GetReal");
        if (v == NULL) {
            for (size_t j = i; j < nvr; j++) value[j] = NAN;
            return fmi2Error;
        }
        value[i] = mi->reals[v->index];
        model_real_read(mi, v->index);
    }
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", MASK_Get);
    CHECK_ARRAYS("fmi2GetInteger");
    fmi2Status status = refresh_outputs(mi);
    if (status == fmi2Error) return status;
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v = variable(mi, vr[i], CV_INTEGER, "fmi2GetInteger");
        if (v == NULL) return fmi2Error;
        value[i] = mi->integers[v->index];
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", MASK_Get);
    CHECK_ARRAYS("fmi2GetBoolean");
    fmi2Status status = refresh_outputs(mi);
    if (status == fmi2Error) return status;
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v = variable(mi, vr[i], CV_BOOLEAN, "fmi2GetBoolean");
        if (v == NULL) return fmi2Error;
        value[i] = mi->booleans[v->index] ? fmi2True : fmi2False;
    }
    return status;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    BEGIN("fmi2GetString", MASK_Get);
    CHECK_ARRAYS("fmi2GetString");
    fmi2Status status = refresh_outputs(mi);
    if (status == fmi2Error) return status;
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v = variable(mi, vr[i], CV_STRING, "fmi2GetString");
        if (v == NULL) return fmi2Error;
        value[i] = mi->strings[v->index]; /* valid until the string is set again */
    }
    return status;
}

/* Setters check every value first and store none if one is refused. */

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    BEGIN("fmi2SetReal", MASK_Set);
    CHECK_ARRAYS("fmi2SetReal");
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v;
        if (vr[i] < NUMBER_OF_VARIABLES) {   /* the common case: a finite input in range */
            const double x = value[i];
            v = &COBOT_VARIABLES[vr[i]];
            if (v->type == CV_REAL && v->causality == CV_INPUT && v->variability != CV_CONSTANT &&
                isfinite(x) && !(v->has_min && x < v->min) && !(v->has_max && x > v->max))
                continue;
        }
        v = variable(mi, vr[i], CV_REAL, "fmi2SetReal");   /* the checks that log why */
        if (v == NULL || !settable(mi, v, "fmi2SetReal") || !check_real(mi, v, value[i], "fmi2SetReal"))
            return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) mi->reals[COBOT_VARIABLES[vr[i]].index] = value[i];
    mi->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", MASK_Set);
    CHECK_ARRAYS("fmi2SetInteger");
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v = variable(mi, vr[i], CV_INTEGER, "fmi2SetInteger");
        if (v == NULL || !settable(mi, v, "fmi2SetInteger") ||
            !check_integer(mi, v, value[i], "fmi2SetInteger"))
            return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) mi->integers[COBOT_VARIABLES[vr[i]].index] = value[i];
    mi->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", MASK_Set);
    CHECK_ARRAYS("fmi2SetBoolean");
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v = variable(mi, vr[i], CV_BOOLEAN, "fmi2SetBoolean");
        if (v == NULL || !settable(mi, v, "fmi2SetBoolean")) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) mi->booleans[COBOT_VARIABLES[vr[i]].index] = value[i] ? 1 : 0;
    mi->outputs_dirty = 1;
    return fmi2OK;
}

/* 1 if ``s`` is well-formed UTF-8 (no overlong forms, no surrogates). */
static int is_utf8(const char *s) {
    const unsigned char *p = (const unsigned char *)s;
    while (*p) {
        int extra = *p < 0x80 ? 0 : (*p & 0xE0) == 0xC0 ? 1 : (*p & 0xF0) == 0xE0 ? 2
                  : (*p & 0xF8) == 0xF0 ? 3 : -1;
        unsigned long code = extra == 0 ? *p : extra == 1 ? (*p & 0x1Fu) : extra == 2 ? (*p & 0x0Fu)
                           : (*p & 0x07u);
        if (extra < 0) return 0;
        for (int i = 1; i <= extra; i++) {
            if ((p[i] & 0xC0) != 0x80) return 0;
            code = (code << 6) | (p[i] & 0x3Fu);
        }
        if ((extra == 1 && code < 0x80) || (extra == 2 && code < 0x800) || (extra == 3 && code < 0x10000)
            || code > 0x10FFFF || (code >= 0xD800 && code <= 0xDFFF))
            return 0;
        p += extra + 1;
    }
    return 1;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    BEGIN("fmi2SetString", MASK_Set);
    CHECK_ARRAYS("fmi2SetString");
    for (size_t i = 0; i < nvr; i++) {
        const CobotVariable *v = variable(mi, vr[i], CV_STRING, "fmi2SetString");
        if (v == NULL || !settable(mi, v, "fmi2SetString")) return fmi2Error;
        if (value[i] == NULL)
            return refuse(mi, "fmi2SetString: '%s' = NULL; expected a string", v->name);
        if (!is_utf8(value[i]))
            return refuse(mi, "fmi2SetString: '%s' is not UTF-8; expected a UTF-8 string", v->name);
    }
    for (size_t i = 0; i < nvr; i++) {
        /* copy first: value[i] may be a string this FMU returned by fmi2GetString */
        char *copy = copy_string(value[i]);
        int k = COBOT_VARIABLES[vr[i]].index;
        if (copy == NULL) return refuse(mi, "fmi2SetString: out of memory");
        free(mi->strings[k]);
        mi->strings[k] = copy;
    }
    mi->outputs_dirty = 1;
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------- */
/* FMU state                                                                           */
/* ---------------------------------------------------------------------------------- */

/* One address per FMU library: a state made by another FMU of this project carries the
 * same magic but another owner, and is refused before anything beyond these first two
 * fields (the same in every FMU's FmuState) is read. */
static const char state_owner = 0;

static FmuState *as_state(ModelInstance *mi, fmi2FMUstate state, const char *function) {
    FmuState *s = (FmuState *)state;
    if (s == NULL) {
        model_log(mi, MODEL_ERROR, "%s: FMUstate is NULL", function);
        return NULL;
    }
    if (s->magic != STATE_MAGIC || s->owner != &state_owner) {
        model_log(mi, MODEL_ERROR, "%s: FMUstate was not made by fmi2GetFMUstate or "
                  "fmi2DeSerializeFMUstate of this FMU, or was freed", function);
        return NULL;
    }
    return s;
}

static void release_state(FmuState *s) {
    free_strings(s->strings);
    free(s->model_bytes);
    s->model_bytes = NULL;
    s->model_size = 0;
}

static void destroy_state(FmuState *s) {
    if (s == NULL) return;
    release_state(s);
    s->magic = 0;
    free(s);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", MASK_GetFMUstate);
    Layer *L = layer_of(mi);
    FmuState *s;
    if (FMUstate == NULL) return refuse(mi, "fmi2GetFMUstate: FMUstate is NULL");
    if (*FMUstate != NULL) { /* reuse the state the master passes in */
        s = as_state(mi, *FMUstate, "fmi2GetFMUstate");
        if (s == NULL) return fmi2Error;
        release_state(s);
    } else {
        s = (FmuState *)calloc(1, sizeof(FmuState));
        if (s == NULL) return refuse(mi, "fmi2GetFMUstate: out of memory");
        s->magic = STATE_MAGIC;
        s->owner = &state_owner;
    }
    s->phase = L->phase;
    s->time = mi->time;
    s->start_time = L->start_time;
    s->stop_time = L->stop_time;
    s->stop_time_defined = L->stop_time_defined;
    s->model_terminated = L->model_terminated;
    s->outputs_dirty = mi->outputs_dirty;
    memcpy(s->reals, mi->reals, sizeof s->reals);
    memcpy(s->integers, mi->integers, sizeof s->integers);
    memcpy(s->booleans, mi->booleans, sizeof s->booleans);
    s->model_size = model_state_size(mi);
    s->model_bytes = malloc(s->model_size + 1);
    int complete = s->model_bytes != NULL;
    for (int i = 0; i < NUMBER_OF_STRINGS && complete; i++) {
        s->strings[i] = copy_string(mi->strings[i]);
        complete = s->strings[i] != NULL;
    }
    if (!complete) {
        if (*FMUstate == NULL) destroy_state(s);
        else release_state(s);
        return refuse(mi, "fmi2GetFMUstate: out of memory");
    }
    model_state_write(mi, s->model_bytes);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", MASK_SetFMUstate);
    Layer *L = layer_of(mi);
    FmuState *s = as_state(mi, FMUstate, "fmi2SetFMUstate");
    char *strings[NUMBER_OF_STRINGS + 1] = {NULL};
    ModelStatus status;
    if (s == NULL) return fmi2Error;
    for (int i = 0; i < NUMBER_OF_STRINGS; i++) {
        strings[i] = copy_string(s->strings[i]);
        if (strings[i] == NULL) {
            free_strings(strings);
            return refuse(mi, "fmi2SetFMUstate: out of memory");
        }
    }
    free_strings(mi->strings);
    for (int i = 0; i < NUMBER_OF_STRINGS; i++) mi->strings[i] = strings[i];
    memcpy(mi->reals, s->reals, sizeof s->reals);
    memcpy(mi->integers, s->integers, sizeof s->integers);
    memcpy(mi->booleans, s->booleans, sizeof s->booleans);
    mi->time = s->time;
    mi->outputs_dirty = s->outputs_dirty;
    L->start_time = s->start_time;
    L->stop_time = s->stop_time;
    L->stop_time_defined = s->stop_time_defined;
    L->model_terminated = s->model_terminated;
    L->phase = s->phase;
    status = model_state_read(mi, s->model_bytes, s->model_size);
    if (status == MODEL_ERROR || status == MODEL_DISCARD) {
        L->phase = PHASE_ERROR;
        return refuse(mi, "fmi2SetFMUstate: the model could not restore its state");
    }
    return (fmi2Status)status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", MASK_FreeFMUstate);
    FmuState *s;
    if (FMUstate == NULL) return refuse(mi, "fmi2FreeFMUstate: FMUstate is NULL");
    if (*FMUstate == NULL) return fmi2OK;
    s = as_state(mi, *FMUstate, "fmi2FreeFMUstate");
    if (s == NULL) return fmi2Error;
    destroy_state(s);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialised layout (native byte order, which the header records):
 *   "COBOTFMU" | u32 version | u32 byte-order mark 0x01020304 | u32 GUID length | GUID |
 *   u32 counts (reals, integers, booleans, strings) x4 | i32 phase, stop_time_defined,
 *   model_terminated, outputs_dirty | f64 time, start_time, stop_time | f64 reals[] |
 *   i32 integers[] | i32 booleans[] | per string: u32 length, bytes | u64 model size,
 *   model bytes | u32 FNV-1a checksum of everything before it. */

typedef struct { unsigned char *data; size_t size, at; int ok; } Cursor;

static void put(Cursor *cur, const void *src, size_t n) {
    if (cur->data != NULL && cur->at + n <= cur->size) memcpy(cur->data + cur->at, src, n);
    cur->at += n;
}

static void put_u32(Cursor *cur, uint32_t x) { put(cur, &x, sizeof x); }

static void get(Cursor *cur, void *dst, size_t n) {
    if (!cur->ok || n > cur->size - cur->at) {
        cur->ok = 0;
        return;
    }
    memcpy(dst, cur->data + cur->at, n);
    cur->at += n;
}

static uint32_t get_u32(Cursor *cur) {
    uint32_t x = 0;
    get(cur, &x, sizeof x);
    return x;
}

static uint32_t fnv1a(const unsigned char *data, size_t n) {
    uint32_t h = 2166136261u;
    for (size_t i = 0; i < n; i++) h = (h ^ data[i]) * 16777619u;
    return h;
}

static void write_state(Cursor *cur, const FmuState *s) {
    const char *guid = INSTANTIATION_TOKEN;
    int32_t flags[4] = {s->phase, s->stop_time_defined, s->model_terminated, s->outputs_dirty};
    double times[3] = {s->time, s->start_time, s->stop_time};
    uint64_t model_size = s->model_size;
    put(cur, SERIAL_MAGIC, 8);
    put_u32(cur, SERIAL_VERSION);
    put_u32(cur, 0x01020304u);
    put_u32(cur, (uint32_t)strlen(guid));
    put(cur, guid, strlen(guid));
    put_u32(cur, NUMBER_OF_REALS);
    put_u32(cur, NUMBER_OF_INTEGERS);
    put_u32(cur, NUMBER_OF_BOOLEANS);
    put_u32(cur, NUMBER_OF_STRINGS);
    put(cur, flags, sizeof flags);
    put(cur, times, sizeof times);
    put(cur, s->reals, sizeof(double) * NUMBER_OF_REALS);
    for (int i = 0; i < NUMBER_OF_INTEGERS; i++) { int32_t x = s->integers[i]; put(cur, &x, 4); }
    for (int i = 0; i < NUMBER_OF_BOOLEANS; i++) { int32_t x = s->booleans[i]; put(cur, &x, 4); }
    for (int i = 0; i < NUMBER_OF_STRINGS; i++) {
        put_u32(cur, (uint32_t)strlen(s->strings[i]));
        put(cur, s->strings[i], strlen(s->strings[i]));
    }
    put(cur, &model_size, sizeof model_size);
    put(cur, s->model_bytes, s->model_size);
    if (cur->data != NULL) put_u32(cur, fnv1a(cur->data, cur->at));
    else cur->at += 4;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", MASK_Serialize);
    FmuState *s = as_state(mi, FMUstate, "fmi2SerializedFMUstateSize");
    Cursor cur = {NULL, 0, 0, 1};
    if (s == NULL) return fmi2Error;
    if (size == NULL) return refuse(mi, "fmi2SerializedFMUstateSize: size is NULL");
    write_state(&cur, s);
    *size = cur.at;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    BEGIN("fmi2SerializeFMUstate", MASK_Serialize);
    FmuState *s = as_state(mi, FMUstate, "fmi2SerializeFMUstate");
    Cursor measure = {NULL, 0, 0, 1};
    Cursor cur;
    if (s == NULL) return fmi2Error;
    if (serializedState == NULL) return refuse(mi, "fmi2SerializeFMUstate: serializedState is NULL");
    write_state(&measure, s);
    if (size < measure.at)
        return refuse(mi, "fmi2SerializeFMUstate: the buffer has %u bytes, the state needs %u "
                      "(fmi2SerializedFMUstateSize)", (unsigned)size, (unsigned)measure.at);
    cur.data = (unsigned char *)serializedState;
    cur.size = size;
    cur.at = 0;
    cur.ok = 1;
    write_state(&cur, s);
    return fmi2OK;
}

/* Parse ``bytes`` into ``s`` (strings and model bytes allocated); 0 after logging why not. */
static int read_state(ModelInstance *mi, const unsigned char *bytes, size_t size, FmuState *s) {
    const char *guid = INSTANTIATION_TOKEN;
    const char *what = "fmi2DeSerializeFMUstate";
    Cursor cur = {(unsigned char *)bytes, size, 0, 1};
    char magic[8], other[128];
    uint32_t version, bom, n, checksum, counts[4];
    int32_t flags[4];
    double times[3];
    uint64_t model_size;
    if (size < 12) return !refuse(mi, "%s: %u bytes are not a serialised FMU state (truncated?)", what, (unsigned)size);
    get(&cur, magic, 8);
    if (memcmp(magic, SERIAL_MAGIC, 8) != 0)
        return !refuse(mi, "%s: the bytes are not a serialised state of a cobotfmi native FMU", what);
    version = get_u32(&cur);
    if (version != SERIAL_VERSION)
        return !refuse(mi, "%s: the state has format version %u, this FMU reads version %u", what,
                       (unsigned)version, SERIAL_VERSION);
    bom = get_u32(&cur);
    if (bom != 0x01020304u)
        return !refuse(mi, "%s: the state was serialised on a machine of another byte order", what);
    n = get_u32(&cur);
    if (!cur.ok || n >= sizeof other) return !refuse(mi, "%s: truncated or corrupt state", what);
    get(&cur, other, n);
    other[cur.ok ? n : 0] = '\0';
    if (!cur.ok) return !refuse(mi, "%s: truncated or corrupt state (%u bytes)", what, (unsigned)size);
    if (strcmp(other, guid) != 0)
        return !refuse(mi, "%s: the state belongs to the FMU with GUID %s, not to this one (%s)",
                       what, other, guid);
    if (size < 4 || fnv1a(bytes, size - 4) != (memcpy(&checksum, bytes + size - 4, 4), checksum))
        return !refuse(mi, "%s: truncated or corrupt state (%u bytes; checksum mismatch)", what,
                       (unsigned)size);
    for (int i = 0; i < 4; i++) counts[i] = get_u32(&cur);
    if (counts[0] != NUMBER_OF_REALS || counts[1] != NUMBER_OF_INTEGERS ||
        counts[2] != NUMBER_OF_BOOLEANS || counts[3] != NUMBER_OF_STRINGS)
        return !refuse(mi, "%s: the state has another variable set", what);
    get(&cur, flags, sizeof flags);
    get(&cur, times, sizeof times);
    get(&cur, s->reals, sizeof(double) * NUMBER_OF_REALS);
    for (int i = 0; i < NUMBER_OF_INTEGERS; i++) { int32_t x = 0; get(&cur, &x, 4); s->integers[i] = x; }
    for (int i = 0; i < NUMBER_OF_BOOLEANS; i++) { int32_t x = 0; get(&cur, &x, 4); s->booleans[i] = x; }
    for (int i = 0; i < NUMBER_OF_STRINGS && cur.ok; i++) {
        n = get_u32(&cur);
        if (!cur.ok || n > size) { cur.ok = 0; break; }
        s->strings[i] = (char *)malloc((size_t)n + 1);
        if (s->strings[i] == NULL) return !refuse(mi, "%s: out of memory", what);
        get(&cur, s->strings[i], n);
        s->strings[i][cur.ok ? n : 0] = '\0';
    }
    get(&cur, &model_size, sizeof model_size);
    if (!cur.ok || model_size > size) return !refuse(mi, "%s: truncated or corrupt state", what);
    s->model_size = (size_t)model_size;
    s->model_bytes = malloc(s->model_size + 1);
    if (s->model_bytes == NULL) return !refuse(mi, "%s: out of memory", what);
    get(&cur, s->model_bytes, s->model_size);
    if (!cur.ok || cur.at + 4 != size) return !refuse(mi, "%s: truncated or corrupt state", what);
    if (!(flags[0] & MASK_GetFMUstate) || (flags[0] & (flags[0] - 1)) != 0)
        return !refuse(mi, "%s: corrupt state (phase %d)", what, (int)flags[0]);
    for (int i = 0; i < NUMBER_OF_STRINGS; i++)
        if (s->strings[i] == NULL) return !refuse(mi, "%s: truncated or corrupt state", what);
    s->phase = flags[0];
    s->stop_time_defined = flags[1];
    s->model_terminated = flags[2];
    s->outputs_dirty = flags[3];
    s->time = times[0];
    s->start_time = times[1];
    s->stop_time = times[2];
    return 1;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", MASK_Serialize);
    FmuState *s;
    if (serializedState == NULL || FMUstate == NULL)
        return refuse(mi, "fmi2DeSerializeFMUstate: serializedState or FMUstate is NULL");
    if (*FMUstate != NULL && as_state(mi, *FMUstate, "fmi2DeSerializeFMUstate") == NULL)
        return fmi2Error;
    s = (FmuState *)calloc(1, sizeof(FmuState));
    if (s == NULL) return refuse(mi, "fmi2DeSerializeFMUstate: out of memory");
    s->magic = STATE_MAGIC;
    s->owner = &state_owner;
    if (!read_state(mi, (const unsigned char *)serializedState, size, s)) {
        destroy_state(s);
        return fmi2Error;
    }
    if (*FMUstate != NULL) { /* overwrite the state the master passes in, in place */
        FmuState *existing = (FmuState *)*FMUstate;
        release_state(existing);
        *existing = *s;
        free(s);
        return fmi2OK;
    }
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ModelInstance *mi = (ModelInstance *)c;
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (mi == NULL) return fmi2Error;
    return refuse(mi, "fmi2GetDirectionalDerivative is not supported "
                  "(providesDirectionalDerivative is false)");
}

/* ---------------------------------------------------------------------------------- */
/* Co-simulation                                                                       */
/* ---------------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", MASK_InputDerivatives);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return refuse(mi, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", MASK_OutputDerivatives);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return refuse(mi, "fmi2GetRealOutputDerivatives is not supported "
                  "(maxOutputDerivativeOrder is 0)");
}

static int is_close(double a, double b) {
    double scale = fabs(a) > fabs(b) ? fabs(a) : fabs(b);
    return fabs(a - b) <= TIME_EPSILON * (scale > 1.0 ? scale : 1.0);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN("fmi2DoStep", MASK_DoStep);
    Layer *L = layer_of(mi);
    ModelStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!isfinite(currentCommunicationPoint) || !is_close(currentCommunicationPoint, mi->time)) {
        char given[32], expected[32];
        format_double(given, sizeof given, currentCommunicationPoint);
        format_double(expected, sizeof expected, mi->time);
        return refuse(mi, "fmi2DoStep: currentCommunicationPoint = %s, but the FMU is at t = %s "
                      "(the end of the last step); step refused", given, expected);
    }
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize))
        return refuse(mi, "fmi2DoStep: communicationStepSize = %g; expected a positive finite "
                      "step; step refused", communicationStepSize);
    /* outputs_dirty tells the model whether inputs were set since its outputs were written
       (1, the layer's mark); a model may leave another nonzero value in it (the controller's
       OUTPUTS_AFTER_STEP) to write its outputs only when a get needs them */
    status = model_do_step(mi, currentCommunicationPoint, communicationStepSize);
    if (status == MODEL_ERROR) return from_model(mi, status);
    if (status == MODEL_DISCARD) {
        L->phase = PHASE_STEP_FAILED;
        L->model_terminated = 1;
        return fmi2Discard;
    }
    mi->time = currentCommunicationPoint + communicationStepSize;
    if (mi->outputs_dirty == 1) mi->outputs_dirty = 0;
    return (fmi2Status)status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ModelInstance *mi = (ModelInstance *)c;
    if (mi == NULL) return fmi2Error;
    return refuse(mi, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending here; nothing to cancel");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", MASK_GetStatus);
    (void)s; (void)value;
    return refuse(mi, "fmi2GetStatus: fmi2DoStep never returns fmi2Pending here; no status to ask for");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", MASK_GetStatus);
    if (value == NULL) return refuse(mi, "fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime)
        return refuse(mi, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    *value = mi->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", MASK_GetStatus);
    (void)s; (void)value;
    return refuse(mi, "fmi2GetIntegerStatus: no integer status is defined");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", MASK_GetStatus);
    if (value == NULL) return refuse(mi, "fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated)
        return refuse(mi, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    *value = layer_of(mi)->model_terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", MASK_GetStatus);
    (void)s; (void)value;
    return refuse(mi, "fmi2GetStringStatus: fmi2DoStep never returns fmi2Pending here; no status");
}

#ifdef COBOT_MODEL_EXCHANGE
#include "fmi2_model_exchange.h"   /* the model-exchange functions, over this layer */
#endif
