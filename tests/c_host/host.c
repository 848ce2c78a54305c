/*
 * A minimal FMI 2.0 co-simulation master in C, as a Modelica or system tool
 * loads FMUs: dlopen the binary of each extracted FMU, instantiate, set the
 * parameters, initialise, step, write a CSV, terminate, free, dlclose.
 *
 * It does exactly what the project's master (cobotfmi.cosim.Engine, Gauss-Seidel) does:
 *
 *   instantiate every component (visible = false, loggingOn = true);
 *   fmi2SetupExperiment(toleranceDefined = false, start, stopDefined = true, stop);
 *   set the parameter values;
 *   fmi2EnterInitializationMode on all; exchange;
 *   fmi2ExitInitializationMode on all; exchange; record t_0;
 *   for k = 0 .. n-1: fmi2DoStep(t_k, h) on all (t_k = start + k h);
 *                     exchange; record if k + 1 is on the output grid or last;
 *   fmi2Terminate and fmi2FreeInstance on all, in reverse order; dlclose.
 *
 * "exchange" is the master's Gauss-Seidel pass: for each component in the
 * configured (dependency) order, set its inputs whose source comes earlier
 * from the values already read, then read its connected outputs; finally set
 * the inputs whose source comes later (or is the component itself).  Record-
 * only outputs are read after the exchange, at recorded points only.
 *
 * Usage: host CONFIG
 *
 * CONFIG is a text file, one directive per line ('#' starts a comment line):
 *
 *   step_size H | start_time T0 | stop_time T1 | record_every N
 *   csv PATH | log PATH
 *   component NAME UNZIPPED_DIR MODEL_IDENTIFIER GUID     (in evaluation order)
 *   param NAME R|I|B|S VR VALUE                           (S: the rest of the line)
 *   connect SOURCE_NAME SOURCE_VR TARGET_NAME TARGET_VR   (Real variables)
 *   record COLUMN NAME VR                                 (Real variables)
 *
 * FMU log messages go to the log file; those with status warning or worse
 * also to stderr.  Exit status 0 after a complete run and a clean shutdown,
 * 1 if an FMI call fails (the message names the component, call and time),
 * 2 for a bad configuration.
 *
 * Built for Windows (_WIN32; e.g. zig cc -target x86_64-windows-gnu) it loads
 * binaries/win64/<id>.dll with LoadLibrary, elsewhere binaries/linux64/<id>.so
 * with dlopen; the rest is the same C.
 *
 * The Python FMUs built with pythonfmu need the Python shared library loaded
 * globally before they are (LD_PRELOAD=/path/to/libpython3.X.so.1.0) and
 * their packages (numpy) importable by the embedded interpreter.
 */
#define _GNU_SOURCE
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
#define PLATFORM_BINARY "binaries/win64/%s.dll"
static Library library_open(const char *path) { return LoadLibraryA(path); }
static void *library_symbol(Library lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static void library_close(Library lib) { FreeLibrary(lib); }
static const char *library_error(void)
{
    static char text[64];
    snprintf(text, sizeof text, "LoadLibrary error %lu", (unsigned long)GetLastError());
    return text;
}
#else
#include <dlfcn.h>
typedef void *Library;
#define PLATFORM_BINARY "binaries/linux64/%s.so"
static Library library_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(Library lib, const char *name) { return dlsym(lib, name); }
static void library_close(Library lib) { dlclose(lib); }
static const char *library_error(void) { return dlerror(); }
#endif

#include "fmi2Functions.h"

#define MAX_COMPONENTS 16
#define MAX_VARS 256
#define MAX_PARAMS 512
#define MAX_LINKS 256
#define MAX_RECORDS 256
#define MAX_LINE 8192

typedef struct {
    char name[256];
    char dir[4096];
    char id[256];
    char guid[256];
    Library lib;
    fmi2Component inst;
    int initialized;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2DoStepTYPE *doStep;
    fmi2GetRealTYPE *getReal;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    /* connected outputs, read in every exchange */
    size_t n_out;
    fmi2ValueReference out_vr[MAX_VARS];
    double out_val[MAX_VARS];
    /* outputs recorded but not connected, read at recorded points */
    size_t n_rec;
    fmi2ValueReference rec_vr[MAX_VARS];
    double rec_val[MAX_VARS];
    /* inputs fed from earlier (forward) and later or same (backward) components */
    size_t n_fwd, n_bwd;
    fmi2ValueReference fwd_vr[MAX_VARS], bwd_vr[MAX_VARS];
    double fwd_val[MAX_VARS], bwd_val[MAX_VARS];
    const double *fwd_src[MAX_VARS], *bwd_src[MAX_VARS];
} Component;

typedef struct {
    int comp;
    char type;
    fmi2ValueReference vr;
    char value[MAX_LINE];
} Param;

typedef struct {
    char column[256];
    const double *value;
} Record;

static Component components[MAX_COMPONENTS];
static size_t n_components;
static Param params[MAX_PARAMS];
static size_t n_params;
static Record records[MAX_RECORDS];
static size_t n_records;
static double step_size = 1e-3, start_time = 0.0, stop_time = -1.0;
static long record_every = 1;
static char csv_path[4096], log_path[4096];
static FILE *log_file;
static double current_time;

static void fmu_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                       fmi2String category, fmi2String message, ...)
{
    char text[MAX_LINE];
    va_list args;
    (void)env;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    if (log_file) {
        fprintf(log_file, "[%s] status=%d category=%s: %s\n", instance ? instance : "?", (int)status,
                category ? category : "", text);
        fflush(log_file);
    }
    if (status >= fmi2Warning)
        fprintf(stderr, "host: FMU log [%s] status=%d: %s\n", instance ? instance : "?", (int)status, text);
}

static const fmi2CallbackFunctions callbacks = {fmu_logger, calloc, free, NULL, NULL};

static void copy_string(char *target, size_t size, const char *source)
{
    size_t n = strlen(source);
    if (n >= size) n = size - 1;
    memcpy(target, source, n);
    target[n] = '\0';
}

static int find_component(const char *name)
{
    for (size_t i = 0; i < n_components; ++i)
        if (strcmp(components[i].name, name) == 0) return (int)i;
    return -1;
}

static void config_error(const char *file, int line, const char *what)
{
    fprintf(stderr, "host: %s:%d: %s\n", file, line, what);
    exit(2);
}

/* index of vr in the connected outputs of c, added if needed */
static const double *output_slot(Component *c, fmi2ValueReference vr)
{
    for (size_t j = 0; j < c->n_out; ++j)
        if (c->out_vr[j] == vr) return &c->out_val[j];
    if (c->n_out == MAX_VARS) return NULL;
    c->out_vr[c->n_out] = vr;
    return &c->out_val[c->n_out++];
}

static void read_config(const char *file)
{
    FILE *f = fopen(file, "r");
    char line[MAX_LINE];
    int number = 0;
    /* records are resolved after all connections are known */
    static struct { char column[256]; int comp; fmi2ValueReference vr; } pending[MAX_RECORDS];
    size_t n_pending = 0;
    if (!f) {
        perror(file);
        exit(2);
    }
    while (fgets(line, sizeof line, f)) {
        char key[64], a[4096], b[4096], c[4096], d[4096];
        int offset = 0;
        ++number;
        line[strcspn(line, "\r\n")] = '\0';
        if (line[0] == '#' || line[0] == '\0') continue;
        if (sscanf(line, "%63s", key) != 1) continue;
        if (strcmp(key, "step_size") == 0) {
            if (sscanf(line, "%*s %lf", &step_size) != 1) config_error(file, number, "step_size needs a number");
        } else if (strcmp(key, "start_time") == 0) {
            if (sscanf(line, "%*s %lf", &start_time) != 1) config_error(file, number, "start_time needs a number");
        } else if (strcmp(key, "stop_time") == 0) {
            if (sscanf(line, "%*s %lf", &stop_time) != 1) config_error(file, number, "stop_time needs a number");
        } else if (strcmp(key, "record_every") == 0) {
            if (sscanf(line, "%*s %ld", &record_every) != 1 || record_every < 1)
                config_error(file, number, "record_every needs a positive integer");
        } else if (strcmp(key, "csv") == 0) {
            if (sscanf(line, "%*s %4095s", csv_path) != 1) config_error(file, number, "csv needs a path");
        } else if (strcmp(key, "log") == 0) {
            if (sscanf(line, "%*s %4095s", log_path) != 1) config_error(file, number, "log needs a path");
        } else if (strcmp(key, "component") == 0) {
            Component *comp;
            if (n_components == MAX_COMPONENTS) config_error(file, number, "too many components");
            comp = &components[n_components];
            if (sscanf(line, "%*s %255s %4095s %255s %255s", comp->name, comp->dir, comp->id, comp->guid) != 4)
                config_error(file, number, "component needs NAME DIR MODEL_IDENTIFIER GUID");
            if (find_component(comp->name) >= 0) config_error(file, number, "component defined twice");
            ++n_components;
        } else if (strcmp(key, "param") == 0) {
            Param *p;
            unsigned vr;
            char type;
            if (n_params == MAX_PARAMS) config_error(file, number, "too many parameters");
            p = &params[n_params];
            if (sscanf(line, "%*s %4095s %c %u %n", a, &type, &vr, &offset) < 3)
                config_error(file, number, "param needs NAME TYPE VR VALUE");
            if ((p->comp = find_component(a)) < 0) config_error(file, number, "param: unknown component");
            if (!strchr("RIBS", type)) config_error(file, number, "param: TYPE must be R, I, B or S");
            p->type = type;
            p->vr = vr;
            /* the value is the rest of the line (for strings: possibly empty, with spaces) */
            copy_string(p->value, sizeof p->value, offset > 0 && (size_t)offset <= strlen(line) ? line + offset : "");
            if (type != 'S' && p->value[0] == '\0') config_error(file, number, "param: missing value");
            ++n_params;
        } else if (strcmp(key, "connect") == 0) {
            unsigned svr, tvr;
            int s, t;
            const double *slot;
            Component *target;
            if (sscanf(line, "%*s %4095s %u %4095s %u", a, &svr, b, &tvr) != 4)
                config_error(file, number, "connect needs SOURCE VR TARGET VR");
            s = find_component(a);
            t = find_component(b);
            if (s < 0 || t < 0) config_error(file, number, "connect: unknown component");
            slot = output_slot(&components[s], svr);
            if (!slot) config_error(file, number, "too many outputs");
            target = &components[t];
            if (s < t) {
                target->fwd_vr[target->n_fwd] = tvr;
                target->fwd_src[target->n_fwd++] = slot;
            } else {
                target->bwd_vr[target->n_bwd] = tvr;
                target->bwd_src[target->n_bwd++] = slot;
            }
        } else if (strcmp(key, "record") == 0) {
            unsigned vr;
            if (n_pending == MAX_RECORDS) config_error(file, number, "too many records");
            if (sscanf(line, "%*s %255s %4095s %u", c, d, &vr) != 3)
                config_error(file, number, "record needs COLUMN COMPONENT VR");
            copy_string(pending[n_pending].column, sizeof pending[n_pending].column, c);
            if ((pending[n_pending].comp = find_component(d)) < 0)
                config_error(file, number, "record: unknown component");
            pending[n_pending++].vr = vr;
        } else {
            config_error(file, number, "unknown directive");
        }
    }
    fclose(f);
    if (n_components == 0) config_error(file, number, "no components");
    if (stop_time <= start_time) config_error(file, number, "stop_time must be greater than start_time");
    if (!csv_path[0]) config_error(file, number, "no csv path");
    for (size_t i = 0; i < n_pending; ++i) {
        Component *comp = &components[pending[i].comp];
        const double *slot = NULL;
        for (size_t j = 0; j < comp->n_out; ++j)
            if (comp->out_vr[j] == pending[i].vr) slot = &comp->out_val[j];
        if (!slot) {
            for (size_t j = 0; j < comp->n_rec; ++j)
                if (comp->rec_vr[j] == pending[i].vr) slot = &comp->rec_val[j];
        }
        if (!slot) {
            comp->rec_vr[comp->n_rec] = pending[i].vr;
            slot = &comp->rec_val[comp->n_rec++];
        }
        copy_string(records[n_records].column, sizeof records[n_records].column, pending[i].column);
        records[n_records++].value = slot;
    }
}

static void *symbol(Component *c, const char *name)
{
    void *f = library_symbol(c->lib, name);
    if (!f) {
        char path[8192];
        snprintf(path, sizeof path, PLATFORM_BINARY, c->id);
        fprintf(stderr, "host: %s: %s not found in %s/%s\n", c->name, name, c->dir, path);
        exit(1);
    }
    return f;
}

static void release(void);

static void check(Component *c, const char *call, fmi2Status status)
{
    if (status <= fmi2Warning) return;
    fprintf(stderr, "host: component '%s': %s at t = %.9g s returned status %d\n", c->name, call, current_time,
            (int)status);
    if (status == fmi2Fatal) c->inst = NULL; /* FMI 2.0: no further call */
    release();
    exit(1);
}

static void load(Component *c)
{
    char path[8192], uri[8192];
    char binary[4096];
    snprintf(binary, sizeof binary, PLATFORM_BINARY, c->id);
    snprintf(path, sizeof path, "%s/%s", c->dir, binary);
    c->lib = library_open(path);
    if (!c->lib) {
        fprintf(stderr, "host: %s: cannot load %s: %s\n", c->name, path, library_error());
        release();
        exit(1);
    }
    c->instantiate = (fmi2InstantiateTYPE *)symbol(c, "fmi2Instantiate");
    c->freeInstance = (fmi2FreeInstanceTYPE *)symbol(c, "fmi2FreeInstance");
    c->setupExperiment = (fmi2SetupExperimentTYPE *)symbol(c, "fmi2SetupExperiment");
    c->enterInitializationMode = (fmi2EnterInitializationModeTYPE *)symbol(c, "fmi2EnterInitializationMode");
    c->exitInitializationMode = (fmi2ExitInitializationModeTYPE *)symbol(c, "fmi2ExitInitializationMode");
    c->terminate = (fmi2TerminateTYPE *)symbol(c, "fmi2Terminate");
    c->doStep = (fmi2DoStepTYPE *)symbol(c, "fmi2DoStep");
    c->getReal = (fmi2GetRealTYPE *)symbol(c, "fmi2GetReal");
    c->setReal = (fmi2SetRealTYPE *)symbol(c, "fmi2SetReal");
    c->setInteger = (fmi2SetIntegerTYPE *)symbol(c, "fmi2SetInteger");
    c->setBoolean = (fmi2SetBooleanTYPE *)symbol(c, "fmi2SetBoolean");
    c->setString = (fmi2SetStringTYPE *)symbol(c, "fmi2SetString");
    snprintf(uri, sizeof uri, "file://%s/resources", c->dir);
    c->inst = c->instantiate(c->name, fmi2CoSimulation, c->guid, uri, &callbacks, fmi2False, fmi2True);
    if (!c->inst) {
        fprintf(stderr, "host: %s: fmi2Instantiate returned NULL\n", c->name);
        release();
        exit(1);
    }
}

static void set_parameter(const Param *p)
{
    Component *c = &components[p->comp];
    fmi2ValueReference vr = p->vr;
    fmi2Status status;
    if (p->type == 'R') {
        fmi2Real v = strtod(p->value, NULL);
        status = c->setReal(c->inst, &vr, 1, &v);
    } else if (p->type == 'I') {
        fmi2Integer v = (fmi2Integer)strtol(p->value, NULL, 10);
        status = c->setInteger(c->inst, &vr, 1, &v);
    } else if (p->type == 'B') {
        fmi2Boolean v = (strcmp(p->value, "true") == 0 || strcmp(p->value, "1") == 0) ? fmi2True : fmi2False;
        status = c->setBoolean(c->inst, &vr, 1, &v);
    } else {
        fmi2String v = p->value;
        status = c->setString(c->inst, &vr, 1, &v);
    }
    check(c, "fmi2Set (parameter)", status);
}

static void exchange(void)
{
    for (size_t i = 0; i < n_components; ++i) {
        Component *c = &components[i];
        if (c->n_fwd) {
            for (size_t j = 0; j < c->n_fwd; ++j) c->fwd_val[j] = *c->fwd_src[j];
            check(c, "fmi2SetReal", c->setReal(c->inst, c->fwd_vr, c->n_fwd, c->fwd_val));
        }
        if (c->n_out) check(c, "fmi2GetReal", c->getReal(c->inst, c->out_vr, c->n_out, c->out_val));
    }
    for (size_t i = 0; i < n_components; ++i) {
        Component *c = &components[i];
        if (!c->n_bwd) continue;
        for (size_t j = 0; j < c->n_bwd; ++j) c->bwd_val[j] = *c->bwd_src[j];
        check(c, "fmi2SetReal", c->setReal(c->inst, c->bwd_vr, c->n_bwd, c->bwd_val));
    }
}

static void record(FILE *csv, double t)
{
    for (size_t i = 0; i < n_components; ++i) {
        Component *c = &components[i];
        if (c->n_rec) check(c, "fmi2GetReal", c->getReal(c->inst, c->rec_vr, c->n_rec, c->rec_val));
    }
    fprintf(csv, "%.17g", t);
    for (size_t j = 0; j < n_records; ++j) fprintf(csv, ",%.17g", *records[j].value);
    fputc('\n', csv);
}

/* Terminate (if initialised) and free every instance, then unload, in reverse order. */
static void release(void)
{
    static int released;
    if (released) return;
    released = 1;
    for (size_t i = n_components; i-- > 0;) {
        Component *c = &components[i];
        if (c->inst && c->initialized) {
            fmi2Status status = c->terminate(c->inst);
            if (status > fmi2Warning)
                fprintf(stderr, "host: component '%s': fmi2Terminate returned status %d\n", c->name, (int)status);
            else
                printf("host: fmi2Terminate(%s) = %d\n", c->name, (int)status);
        }
        if (c->inst) {
            c->freeInstance(c->inst);
            printf("host: fmi2FreeInstance(%s)\n", c->name);
        }
        c->inst = NULL;
    }
    for (size_t i = n_components; i-- > 0;) {
        if (components[i].lib) library_close(components[i].lib);
        components[i].lib = NULL;
    }
    fflush(stdout);
    if (log_file) fclose(log_file);
    log_file = NULL;
}

int main(int argc, char **argv)
{
    FILE *csv;
    long n_steps, next_record;
    if (argc != 2) {
        fprintf(stderr, "usage: %s CONFIG\n", argv[0]);
        return 2;
    }
    read_config(argv[1]);
    n_steps = (long)((stop_time - start_time) / step_size + 0.5);
    if (log_path[0] && !(log_file = fopen(log_path, "w"))) {
        perror(log_path);
        return 2;
    }
    csv = fopen(csv_path, "w");
    if (!csv) {
        perror(csv_path);
        return 2;
    }
    fprintf(csv, "time");
    for (size_t j = 0; j < n_records; ++j) fprintf(csv, ",%s", records[j].column);
    fputc('\n', csv);

    current_time = start_time;
    for (size_t i = 0; i < n_components; ++i) {
        Component *c = &components[i];
        load(c);
        check(c, "fmi2SetupExperiment", c->setupExperiment(c->inst, fmi2False, 0.0, start_time, fmi2True, stop_time));
    }
    for (size_t j = 0; j < n_params; ++j) set_parameter(&params[j]);
    for (size_t i = 0; i < n_components; ++i)
        check(&components[i], "fmi2EnterInitializationMode",
              components[i].enterInitializationMode(components[i].inst));
    exchange();
    for (size_t i = 0; i < n_components; ++i) {
        check(&components[i], "fmi2ExitInitializationMode", components[i].exitInitializationMode(components[i].inst));
        components[i].initialized = 1;
    }
    exchange();
    record(csv, start_time);

    next_record = record_every < n_steps ? record_every : n_steps;
    for (long k = 0; k < n_steps;) {
        current_time = start_time + (double)k * step_size;
        for (size_t i = 0; i < n_components; ++i)
            check(&components[i], "fmi2DoStep",
                  components[i].doStep(components[i].inst, current_time, step_size, fmi2True));
        ++k;
        current_time = start_time + (double)k * step_size;
        exchange();
        if (k == next_record) {
            record(csv, current_time);
            next_record = next_record + record_every < n_steps ? next_record + record_every : n_steps;
        }
    }
    if (fclose(csv) != 0) {
        perror(csv_path);
        release();
        return 1;
    }
    printf("host: %ld steps of %g s to t = %g s\n", n_steps, step_size, current_time);
    release();
    return 0;
}
