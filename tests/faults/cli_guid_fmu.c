/* A minimal FMI 2.0 Co-Simulation FMU for the fault tests, built for one GUID (BUILT_GUID,
 * given with -D when compiling): fmi2Instantiate refuses any other GUID, as the native
 * backend's FMUs do.  One output y (value reference 0) = the current time. */
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef struct { double time; } Instance;

#define EXPORT __attribute__((visibility("default")))

EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }

EXPORT fmi2Component fmi2Instantiate(const char *name, int type, const char *guid, const char *location,
                                     const fmi2CallbackFunctions *functions, int visible, int logging)
{
    (void)type; (void)location; (void)visible; (void)logging;
    if (guid == NULL || strcmp(guid, BUILT_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, 3, "logStatusError",
                              "fmi2Instantiate: GUID %s does not match this binary's %s",
                              guid ? guid : "(null)", BUILT_GUID);
        return NULL;
    }
    Instance *instance = calloc(1, sizeof *instance);
    return instance;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT int fmi2SetDebugLogging(fmi2Component c, int on, size_t n, const char *const *cats) { return 0; }
EXPORT int fmi2SetupExperiment(fmi2Component c, int tol_defined, double tol, double start, int stop_defined,
                               double stop) { ((Instance *)c)->time = start; return 0; }
EXPORT int fmi2EnterInitializationMode(fmi2Component c) { return 0; }
EXPORT int fmi2ExitInitializationMode(fmi2Component c) { return 0; }
EXPORT int fmi2Terminate(fmi2Component c) { return 0; }
EXPORT int fmi2Reset(fmi2Component c) { return 0; }
EXPORT int fmi2DoStep(fmi2Component c, double t, double h, int no_prior)
{
    ((Instance *)c)->time = t + h;
    return 0;
}
EXPORT int fmi2GetReal(fmi2Component c, const unsigned *vr, size_t n, double *value)
{
    for (size_t i = 0; i < n; i++) value[i] = ((Instance *)c)->time;
    return 0;
}
EXPORT int fmi2SetReal(fmi2Component c, const unsigned *vr, size_t n, const double *value) { return 0; }
EXPORT int fmi2GetInteger(fmi2Component c, const unsigned *vr, size_t n, int *value) { return 0; }
EXPORT int fmi2SetInteger(fmi2Component c, const unsigned *vr, size_t n, const int *value) { return 0; }
EXPORT int fmi2GetBoolean(fmi2Component c, const unsigned *vr, size_t n, int *value) { return 0; }
EXPORT int fmi2SetBoolean(fmi2Component c, const unsigned *vr, size_t n, const int *value) { return 0; }
EXPORT int fmi2GetString(fmi2Component c, const unsigned *vr, size_t n, const char **value) { return 0; }
EXPORT int fmi2SetString(fmi2Component c, const unsigned *vr, size_t n, const char *const *value) { return 0; }
EXPORT int fmi2CancelStep(fmi2Component c) { return 0; }
EXPORT int fmi2GetStatus(fmi2Component c, int kind, int *value) { return 3; }
EXPORT int fmi2GetRealStatus(fmi2Component c, int kind, double *value) { return 3; }
EXPORT int fmi2GetIntegerStatus(fmi2Component c, int kind, int *value) { return 3; }
EXPORT int fmi2GetBooleanStatus(fmi2Component c, int kind, int *value) { return 3; }
EXPORT int fmi2GetStringStatus(fmi2Component c, int kind, const char **value) { return 3; }
EXPORT int fmi2SetRealInputDerivatives(fmi2Component c, const unsigned *vr, size_t n, const int *o,
                                       const double *v) { return 3; }
EXPORT int fmi2GetRealOutputDerivatives(fmi2Component c, const unsigned *vr, size_t n, const int *o,
                                        double *v) { return 3; }
EXPORT int fmi2GetFMUstate(fmi2Component c, void **s) { return 3; }
EXPORT int fmi2SetFMUstate(fmi2Component c, void *s) { return 3; }
EXPORT int fmi2FreeFMUstate(fmi2Component c, void **s) { return 3; }
EXPORT int fmi2SerializedFMUstateSize(fmi2Component c, void *s, size_t *n) { return 3; }
EXPORT int fmi2SerializeFMUstate(fmi2Component c, void *s, char *b, size_t n) { return 3; }
EXPORT int fmi2DeSerializeFMUstate(fmi2Component c, const char *b, size_t n, void **s) { return 3; }
EXPORT int fmi2GetDirectionalDerivative(fmi2Component c, const unsigned *u, size_t nu, const unsigned *z,
                                        size_t nz, const double *dv, double *dz) { return 3; }
