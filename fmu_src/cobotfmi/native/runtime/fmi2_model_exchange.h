/* fmi2_model_exchange.h - the FMI 2.0 model-exchange functions over the generic layer of
 * fmi2_functions.c (after the Modelica Reference-FMUs, src/fmi2Functions.c, which serves
 * both kinds from one model).  Included once, at the end of fmi2_functions.c, where
 * config.h defines COBOT_MODEL_EXCHANGE; it uses the layer's phases, logging and checks.
 *
 * Phases of a model-exchange instance (FMI 2.0.4, section 3.2.3): instantiated ->
 * initialization mode -> event mode <-> continuous-time mode -> terminated, with the
 * error phase as for co-simulation.  fmi2DoStep and the co-simulation status functions
 * are refused in the model-exchange phases, and these functions on a co-simulation
 * instance, each with fmi2Error and a message naming the function.
 */

#define MASK_EnterEventMode ME_RUNNING
#define MASK_NewDiscreteStates PHASE_EVENT_MODE
#define MASK_EnterContinuousTimeMode PHASE_EVENT_MODE
#define MASK_CompletedIntegratorStep PHASE_CONTINUOUS_TIME
#define MASK_SetTime ME_RUNNING
#define MASK_SetContinuousStates PHASE_CONTINUOUS_TIME
#define MASK_GetEventIndicators (PHASE_INITIALIZATION | ME_RUNNING | PHASE_TERMINATED | PHASE_ERROR)
#define MASK_GetContinuousStates MASK_GetEventIndicators
#define MASK_GetDerivatives (ME_RUNNING | PHASE_TERMINATED)
#define MASK_GetNominals (PHASE_INSTANTIATED | ME_RUNNING | PHASE_TERMINATED)

/* BEGIN, and the instance must be a model-exchange one. */
#define BEGIN_ME(function, mask)                                                          \
    ModelInstance *mi = (ModelInstance *)c;                                               \
    if (mi == NULL) return fmi2Error;                                                     \
    if (!layer_of(mi)->model_exchange)                                                    \
        return refuse(mi, "%s is a model-exchange function; this instance was instantiated " \
                      "for co-simulation (fmi2Instantiate with fmuType fmi2CoSimulation)", function); \
    if (!allowed(mi, (mask), (function))) return fmi2Error

/* An array argument of the expected length, or fmi2Error naming what was wrong. */
static int me_array(ModelInstance *mi, const char *function, const char *what, const void *array,
                    size_t given, size_t expected)
{
    if (array == NULL && expected > 0) {
        model_log(mi, MODEL_ERROR, "%s: %s is NULL", function, what);
        return 0;
    }
    if (given != expected) {
        model_log(mi, MODEL_ERROR, "%s: %s has %u elements; this FMU has %u", function, what,
                  (unsigned)given, (unsigned)expected);
        return 0;
    }
    return 1;
}

/* In initialization mode the model's state is that of the start values, which the role
 * model sets up lazily with its outputs (model_calculate_outputs). */
static int me_initial_values(ModelInstance *mi)
{
    if (layer_of(mi)->phase != PHASE_INITIALIZATION) return 1;
    return refresh_outputs(mi) != fmi2Error;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN_ME("fmi2EnterEventMode", MASK_EnterEventMode);
    layer_of(mi)->phase = PHASE_EVENT_MODE;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    BEGIN_ME("fmi2NewDiscreteStates", MASK_NewDiscreteStates);
    ModelEventInfo info;
    ModelStatus status;
    if (eventInfo == NULL) return refuse(mi, "fmi2NewDiscreteStates: eventInfo is NULL");
    memset(&info, 0, sizeof info);
    status = model_me_event_update(mi, &info);
    mi->outputs_dirty = 1;
    if (status == MODEL_ERROR || status == MODEL_DISCARD) {
        layer_of(mi)->phase = PHASE_ERROR;
        return fmi2Error;
    }
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = info.terminate ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = info.values_of_states_changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = info.next_event_time_defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = info.next_event_time_defined ? info.next_event_time : 0.0;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN_ME("fmi2EnterContinuousTimeMode", MASK_EnterContinuousTimeMode);
    layer_of(mi)->phase = PHASE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN_ME("fmi2CompletedIntegratorStep", MASK_CompletedIntegratorStep);
    ModelStatus status;
    int event = 0;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return refuse(mi, "fmi2CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL");
    status = model_me_completed_step(mi, &event);
    if (status == MODEL_ERROR || status == MODEL_DISCARD) return from_model(mi, MODEL_ERROR);
    *enterEventMode = event ? fmi2True : fmi2False;
    *terminateSimulation = fmi2False;
    return (fmi2Status)status;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN_ME("fmi2SetTime", MASK_SetTime);
    if (!isfinite(time)) return refuse(mi, "fmi2SetTime: time = %g is not finite; time ignored", time);
    mi->time = time;
    mi->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN_ME("fmi2SetContinuousStates", MASK_SetContinuousStates);
    size_t i;
    if (!me_array(mi, "fmi2SetContinuousStates", "x", x, nx, COBOT_NUMBER_OF_STATES)) return fmi2Error;
    for (i = 0; i < nx; i++) {
        if (!isfinite(x[i]))
            return refuse(mi, "fmi2SetContinuousStates: x[%u] = %g is not a finite number; states "
                          "ignored", (unsigned)i, x[i]);
    }
    model_me_set_states(mi, x);
    mi->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN_ME("fmi2GetDerivatives", MASK_GetDerivatives);
    if (!me_array(mi, "fmi2GetDerivatives", "derivatives", derivatives, nx, COBOT_NUMBER_OF_STATES))
        return fmi2Error;
    return from_model(mi, model_me_derivatives(mi, derivatives));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN_ME("fmi2GetEventIndicators", MASK_GetEventIndicators);
    if (!me_array(mi, "fmi2GetEventIndicators", "eventIndicators", eventIndicators, ni,
                  COBOT_NUMBER_OF_EVENT_INDICATORS))
        return fmi2Error;
    if (!me_initial_values(mi)) return fmi2Error;
    return from_model(mi, model_me_event_indicators(mi, eventIndicators));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN_ME("fmi2GetContinuousStates", MASK_GetContinuousStates);
    if (!me_array(mi, "fmi2GetContinuousStates", "x", x, nx, COBOT_NUMBER_OF_STATES)) return fmi2Error;
    if (!me_initial_values(mi)) return fmi2Error;
    model_me_get_states(mi, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    BEGIN_ME("fmi2GetNominalsOfContinuousStates", MASK_GetNominals);
    if (!me_array(mi, "fmi2GetNominalsOfContinuousStates", "x_nominal", x_nominal, nx,
                  COBOT_NUMBER_OF_STATES))
        return fmi2Error;
    model_me_nominals(mi, x_nominal);
    return fmi2OK;
}
