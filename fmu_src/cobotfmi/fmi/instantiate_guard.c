/* A front library for pythonfmu 0.7.0 FMU binaries (built by cobotfmi.fmi.build).
 *
 * pythonfmu's fmi2Instantiate crashes its host when fmuResourceLocation is NULL
 * (std::logic_error through the C interface) or not the FMU's resources directory
 * (PyObject_Call(NULL) in PySlaveInstance): before any Python code of the FMU runs.
 * This library is the FMU's binaries/linux64/<model>.so; pythonfmu's own library
 * lies beside it as pythonfmu_export.so. fmi2Instantiate checks that the resource
 * location is a file: URI of a directory holding slavemodule.txt; if not, it says so
 * through the logger and returns NULL, as FMI 2.0 prescribes for a failed
 * instantiation. Every other call is forwarded unchanged.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void *inner_library(void)
{
    static void *handle = NULL;
    if (handle == NULL) {
        Dl_info info;
        char path[4096];
        if (dladdr((void *)&inner_library, &info) == 0 || info.dli_fname == NULL) return NULL;
        strncpy(path, info.dli_fname, sizeof path - 32);
        path[sizeof path - 32] = '\0';
        char *slash = strrchr(path, '/');
        strcpy(slash ? slash + 1 : path, "pythonfmu_export.so");
        handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    }
    return handle;
}

/* Log a message with no format directives left in it: hosts whose logger cannot read
 * printf arguments (ctypes callbacks, e.g. fmpy) see it whole. */
static void report(const fmi2CallbackFunctions *functions, fmi2String instanceName, const char *what,
                   const char *detail)
{
    char text[4096], escaped[8200];
    size_t i, n = 0;
    if (functions == NULL || functions->logger == NULL) return;
    snprintf(text, sizeof text, "%s: %s", what, detail ? detail : "(NULL)");
    for (i = 0; text[i] && n + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[n++] = '%';
        escaped[n++] = text[i];
    }
    escaped[n] = '\0';
    functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                      "logStatusError", escaped);
}

static void *inner(const char *name)
{
    void *library = inner_library();
    return library ? dlsym(library, name) : NULL;
}

/* file:///a/b%20c -> /a/b c ; file:/a -> /a ; file://host/a -> /a. Returns 0 if not a file URI. */
static int uri_to_path(const char *uri, char *path, size_t size)
{
    const char *p;
    size_t n = 0;
    if (strncmp(uri, "file:", 5) != 0) return 0;
    p = uri + 5;
    if (strncmp(p, "//", 2) == 0) {
        p += 2;
        while (*p && *p != '/') p++; /* host, usually empty */
    }
    while (*p && n + 1 < size) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            path[n++] = (char)strtol(hex, NULL, 16);
            p += 3;
        } else {
            path[n++] = *p++;
        }
    }
    path[n] = '\0';
    return n > 0;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char path[4096], file[4200];
    const char *problem = NULL;
    FILE *probe;
    if (fmuResourceLocation == NULL || fmuResourceLocation[0] == '\0') {
        problem = "fmuResourceLocation is missing; expected the file: URI of the FMU's resources directory";
    } else if (!uri_to_path(fmuResourceLocation, path, sizeof path)) {
        problem = "fmuResourceLocation is not a file: URI; expected the file: URI of the FMU's resources directory";
    } else {
        snprintf(file, sizeof file, "%s/slavemodule.txt", path);
        probe = fopen(file, "r");
        if (probe == NULL) {
            problem = "fmuResourceLocation is not this FMU's resources directory (no slavemodule.txt there)";
        } else {
            fclose(probe);
        }
    }
    if (problem != NULL) {
        report(functions, instanceName, problem, fmuResourceLocation);
        return NULL;
    }
    fmi2InstantiateTYPE *f = (fmi2InstantiateTYPE *)inner("fmi2Instantiate");
    if (f == NULL) {
        report(functions, instanceName, "cannot load pythonfmu_export.so beside the FMU binary", dlerror());
        return NULL;
    }
    return f(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible, loggingOn);
}

#define FORWARD(result, name, params, args, failure)                   \
    result name params                                                 \
    {                                                                  \
        static name##TYPE *f = NULL;                                   \
        if (f == NULL) f = (name##TYPE *)inner(#name);                 \
        if (f == NULL) return failure;                                 \
        return f args;                                                 \
    }

FORWARD(const char *, fmi2GetTypesPlatform, (void), (), "default")
FORWARD(const char *, fmi2GetVersion, (void), (), "2.0")
FORWARD(fmi2Status, fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]),
        (c, on, n, cat), fmi2Fatal)
FORWARD(fmi2Status, fmi2SetupExperiment,
        (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef, fmi2Real stop),
        (c, tolDef, tol, start, stopDef, stop), fmi2Fatal)
FORWARD(fmi2Status, fmi2EnterInitializationMode, (fmi2Component c), (c), fmi2Fatal)
FORWARD(fmi2Status, fmi2ExitInitializationMode, (fmi2Component c), (c), fmi2Fatal)
FORWARD(fmi2Status, fmi2Terminate, (fmi2Component c), (c), fmi2Fatal)
FORWARD(fmi2Status, fmi2Reset, (fmi2Component c), (c), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),
        (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),
        (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),
        (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),
        (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),
        (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2SetInteger,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2SetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
        (c, vr, n, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s), fmi2Fatal)
FORWARD(fmi2Status, fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s), fmi2Fatal)
FORWARD(fmi2Status, fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s), fmi2Fatal)
FORWARD(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n), fmi2Fatal)
FORWARD(fmi2Status, fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n),
        (c, s, b, n), fmi2Fatal)
FORWARD(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s),
        (c, b, n, s), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz,
         const fmi2Real dv[], fmi2Real dz[]), (c, u, nu, z, nz, dv, dz), fmi2Fatal)
FORWARD(fmi2Status, fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], const fmi2Real v[]),
        (c, vr, n, order, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real v[]),
        (c, vr, n, order, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior),
        (c, t, h, noPrior), fmi2Fatal)
FORWARD(fmi2Status, fmi2CancelStep, (fmi2Component c), (c), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v), fmi2Fatal)
FORWARD(fmi2Status, fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v),
        fmi2Fatal)
FORWARD(fmi2Status, fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v),
        fmi2Fatal)
FORWARD(fmi2Status, fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v),
        fmi2Fatal)

void fmi2FreeInstance(fmi2Component c)
{
    static fmi2FreeInstanceTYPE *f = NULL;
    if (f == NULL) f = (fmi2FreeInstanceTYPE *)inner("fmi2FreeInstance");
    if (f != NULL) f(c);
}
