/* The front library of every pythonfmu FMU of cobotfmi (compiled by cobotfmi.fmi.build).
 *
 * This library is the FMU's binaries/linux64/<model>.so; pythonfmu 0.7.0's own library
 * lies beside it as pythonfmu_export.so. It sees every FMI call and checks, before any
 * Python runs, what pythonfmu does not (measured defects of pythonfmu 0.7.0 in
 * docs/fmi.md: each one crashed the host or was silently accepted):
 *
 *  - fmi2Instantiate: the resource location must be a file: URI (file:/abs,
 *    file:///abs, file://localhost/abs, percent-encoded, UTF-8) of this FMU's resources
 *    directory; pythonfmu receives the decoded form it understands ("file://" + path).
 *    A NULL or empty instance name, a NULL callback structure, a GUID other than the
 *    modelDescription's and a Model Exchange request are refused (NULL + log message).
 *  - the FMI 2.0 co-simulation call sequence (setup, enter/exit initialisation, step,
 *    terminate, reset), and the communication point: finite, step > 0, contiguous.
 *  - FMU states: a state is usable only by the instance that made it and only until
 *    freed; fmi2GetFMUstate into an existing state reuses it; a serialised state
 *    carries the FMU's GUID and is refused by another FMU.
 *  - NULL arrays, NULL or non-UTF-8 strings in fmi2SetString.
 *  - fmi2FreeInstance keeps a few instances for reuse by the next fmi2Instantiate of
 *    the same FMU (through pythonfmu's fmi2Reset), which would leak otherwise; from
 *    the second instantiation on, this library stays loaded for that.
 *  - every call that logs a message with status fmi2Error returns fmi2Error (pythonfmu
 *    returns fmi2OK, or fmi2Discard from fmi2DoStep). Messages of status fmi2Error and
 *    above reach the host's logger even with logging off.
 *
 * A refusal is logged with status fmi2Error, category logStatusError, and returns
 * fmi2Error (NULL from fmi2Instantiate). Everything else is forwarded to pythonfmu.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUARD_MAGIC 0x436f4254u /* "CoBT" */
#define POOLED_MAGIC 0x506f6f6cu
#define POOL_SIZE 8
#define STATE_MAGIC 0x53746154u
#define MAX_CATEGORIES 16
static const char SERIAL_TAG[16] = "cobotfmi-state1";

enum phase { INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED };
static const char *PHASE_NAMES[] = {"instantiated", "initialization", "step", "terminated"};

typedef struct guard_state {
    unsigned magic;
    struct guard_state *next;
    fmi2FMUstate inner;
    int phase, time_known;
    double time;
} GuardState;

typedef struct guard {
    unsigned magic;
    fmi2Component inner;
    fmi2CallbackFunctions host; /* the host's callbacks */
    fmi2CallbackFunctions own;  /* given to pythonfmu: our logger, environment = this */
    char name[256], guid[128], path[4096];
    int logging, error_logged, warning_logged, phase, time_known, setup_done, n_categories;
    char categories[MAX_CATEGORIES][64];
    double time, start, last_successful;
    int wants_to_terminate; /* since a failed fmi2DoStep, as pythonfmu answers */
    GuardState *states;
    struct guard *pool_next;
} Guard;

/* Freed instances kept for reuse, see fmi2FreeInstance. */
static Guard *pool = NULL;
static int pooled = 0;
/* fmi2Instantiate calls through this copy of the library: each copy belongs to one
 * unzipped FMU, and a host that instantiates it once (a master unzipping into a fresh
 * directory per run) gets nothing pooled, which it would never reuse. */
static long instantiations = 0;
static pthread_mutex_t pool_lock = PTHREAD_MUTEX_INITIALIZER;

/* -- pythonfmu's library ------------------------------------------------------------ */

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

static void *inner(const char *name)
{
    void *library = inner_library();
    return library ? dlsym(library, name) : NULL;
}

#define INNER(name) static name##TYPE *f = NULL; if (f == NULL) f = (name##TYPE *)inner(#name);

/* -- logging ------------------------------------------------------------------------ */

/* Hand ``text`` to a host logger with every % doubled: hosts whose logger cannot read
 * printf arguments (ctypes callbacks, e.g. fmpy) see it whole. */
static void emit(const fmi2CallbackFunctions *host, const char *name, fmi2Status status,
                 const char *category, const char *text)
{
    char escaped[8200];
    size_t i, n = 0;
    if (host == NULL || host->logger == NULL) return;
    for (i = 0; text[i] && n + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[n++] = '%';
        escaped[n++] = text[i];
    }
    escaped[n] = '\0';
    host->logger(host->componentEnvironment, name ? name : "?", status, category, escaped);
}

static void report(const fmi2CallbackFunctions *host, const char *name, const char *what, const char *detail)
{
    char text[4096];
    if (detail != NULL && detail[0] == '\0') snprintf(text, sizeof text, "%s", what);
    else snprintf(text, sizeof text, "%s: %s", what, detail ? detail : "(NULL)");
    emit(host, name, fmi2Error, "logStatusError", text);
}

static int category_on(const Guard *g, const char *category)
{
    int i;
    if (g->n_categories == 0) return 1;
    for (i = 0; i < g->n_categories; i++)
        if (category && strcmp(category, g->categories[i]) == 0) return 1;
    return 0;
}

/* The logger pythonfmu calls: notes errors, forwards what the host asked for. */
static void guard_logger(fmi2ComponentEnvironment environment, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    Guard *g = (Guard *)environment;
    char text[8192];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    if (status >= fmi2Error) g->error_logged = 1;
    else if (status == fmi2Warning) g->warning_logged = 1;
    if (status >= fmi2Error || (g->logging && category_on(g, category)))
        emit(&g->host, g->name, status, category, text);
    (void)name; /* pythonfmu's copy of the name is the first instance's (see fmi2FreeInstance) */
}

/* Refuse a call: log why (status fmi2Error) and return fmi2Error. */
static fmi2Status refuse(Guard *g, const char *call, const char *format, ...)
{
    char detail[3000], text[3200];
    va_list args;
    va_start(args, format);
    vsnprintf(detail, sizeof detail, format, args);
    va_end(args);
    snprintf(text, sizeof text, "%s refused: %s", call, detail);
    emit(&g->host, g->name, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

/* The status of a forwarded call: fmi2Error if it logged an error, else pythonfmu's. */
static fmi2Status outcome(Guard *g, fmi2Status status)
{
    if (status < fmi2Error && g->error_logged) return fmi2Error;
    /* a warning logged during an otherwise successful call: "results may be inaccurate" */
    if (status == fmi2OK && g->warning_logged) return fmi2Warning;
    return status;
}

static Guard *guard_of(fmi2Component c)
{
    Guard *g = (Guard *)c;
    if (g == NULL || g->magic != GUARD_MAGIC) return NULL;
    g->error_logged = g->warning_logged = 0;
    return g;
}

/* -- fmi2Instantiate ---------------------------------------------------------------- */

static int hex_value(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* file:///a/b%20c, file:/a, file://localhost/a -> the absolute path. Returns a message
 * saying what is wrong, or NULL. */
static const char *uri_to_path(const char *uri, char *path, size_t size)
{
    const char *p;
    size_t n = 0;
    if (strncmp(uri, "file:", 5) != 0) return "is not a file: URI";
    p = uri + 5;
    if (strncmp(p, "//", 2) == 0) {
        p += 2;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
        else if (*p != '/')
            return "names a remote host (only file:///path and file://localhost/path are local)";
    }
    if (*p != '/') return "is not an absolute file: URI";
    while (*p) {
        if (n + 1 >= size) return "is too long";
        if (p[0] == '%') {
            int high = hex_value(p[1]), low = high < 0 ? -1 : hex_value(p[2]);
            if (low < 0) return "has a % not followed by two hexadecimal digits";
            path[n++] = (char)(high * 16 + low);
            p += 3;
        } else {
            path[n++] = *p++;
        }
    }
    path[n] = '\0';
    while (n > 1 && path[n - 1] == '/') path[--n] = '\0';
    return NULL;
}

/* 1 if ``s`` is well-formed UTF-8 (no overlong forms, no surrogates). */
static int is_utf8(const char *s)
{
    const unsigned char *p = (const unsigned char *)s;
    while (*p) {
        int extra = *p < 0x80 ? 0 : (*p & 0xE0) == 0xC0 ? 1 : (*p & 0xF0) == 0xE0 ? 2 : (*p & 0xF8) == 0xF0 ? 3 : -1;
        uint32_t code = extra == 0 ? *p : extra == 1 ? (*p & 0x1F) : extra == 2 ? (*p & 0x0F) : (*p & 0x07);
        int i;
        if (extra < 0) return 0;
        for (i = 1; i <= extra; i++) {
            if ((p[i] & 0xC0) != 0x80) return 0;
            code = (code << 6) | (p[i] & 0x3F);
        }
        if ((extra == 1 && code < 0x80) || (extra == 2 && code < 0x800) || (extra == 3 && code < 0x10000) ||
            code > 0x10FFFF || (code >= 0xD800 && code <= 0xDFFF))
            return 0;
        p += extra + 1;
    }
    return 1;
}

/* The FMU's GUID into ``guid``; 0 if not found. From <resources>/cobotfmi_guid.txt
 * (written by cobotfmi.fmi.build: hosts need not unzip modelDescription.xml, and fmpy's
 * simulate_fmu does not), else from the guid attribute of <resources>/../modelDescription.xml. */
static int read_guid(const char *resources, char *guid, size_t size)
{
    char file[4200], text[16384], *start, *end;
    size_t n;
    FILE *stream;
    snprintf(file, sizeof file, "%s/cobotfmi_guid.txt", resources);
    if ((stream = fopen(file, "r")) != NULL) {
        n = fread(guid, 1, size - 1, stream);
        fclose(stream);
        guid[n] = '\0';
        while (n > 0 && (guid[n - 1] == '\n' || guid[n - 1] == '\r')) guid[--n] = '\0';
        return n > 0;
    }
    snprintf(file, sizeof file, "%s/../modelDescription.xml", resources);
    stream = fopen(file, "r");
    if (stream == NULL) return 0;
    n = fread(text, 1, sizeof text - 1, stream);
    fclose(stream);
    text[n] = '\0';
    start = strstr(text, "guid=\"");
    if (start == NULL) return 0;
    start += 6;
    end = strchr(start, '"');
    if (end == NULL || (size_t)(end - start) >= size) return 0;
    memcpy(guid, start, (size_t)(end - start));
    guid[end - start] = '\0';
    return 1;
}

/* What is wrong with the resource location (NULL if usable); its path into ``path``. */
static const char *check_resources(const char *location, char *path, size_t size)
{
    char file[4200];
    const char *problem;
    FILE *probe;
    if (location == NULL || location[0] == '\0')
        return "fmuResourceLocation is missing; expected the file: URI of the FMU's resources directory";
    if ((problem = uri_to_path(location, path, size)) != NULL) {
        static char text[256];
        snprintf(text, sizeof text, "fmuResourceLocation %s; expected the file: URI of the FMU's resources directory",
                 problem);
        return text;
    }
    if (!is_utf8(path))
        return "fmuResourceLocation decodes to a path that is not UTF-8, which pythonfmu 0.7.0 cannot load from";
    if (strstr(path, "%20") != NULL)
        return "fmuResourceLocation decodes to a path containing the text %20, which pythonfmu 0.7.0 turns into a "
               "space; unzip the FMU elsewhere";
    snprintf(file, sizeof file, "%s/slavemodule.txt", path);
    probe = fopen(file, "r");
    if (probe == NULL) return "fmuResourceLocation is not this FMU's resources directory (no slavemodule.txt there)";
    fclose(probe);
    return NULL;
}

static const char WRONG_GUID[] = "fmuGUID does not match the guid of this FMU's modelDescription.xml";

/* What is wrong with the other arguments of fmi2Instantiate (NULL if nothing). */
static const char *check_request(fmi2String name, fmi2Type type, fmi2String guid, const char *expected)
{
    if (name == NULL || name[0] == '\0') return "instanceName is NULL or empty; expected a non-empty name";
    if (!is_utf8(name)) return "instanceName is not UTF-8";
    if (type != fmi2CoSimulation)
        return "fmuType is not fmi2CoSimulation; this FMU implements Co-Simulation only";
    if (guid == NULL || strcmp(guid, expected) != 0) return WRONG_GUID;
    return NULL;
}

/* Set up ``g`` for a new instance (fresh or taken from the pool). */
static void start_instance(Guard *g, const fmi2CallbackFunctions *functions, fmi2String name, const char *guid,
                           const char *path, fmi2Boolean loggingOn)
{
    g->magic = GUARD_MAGIC;
    g->host = *functions;
    g->own = *functions; /* pythonfmu keeps a pointer to g->own: it stays where it is */
    g->own.logger = guard_logger;
    g->own.componentEnvironment = g;
    snprintf(g->name, sizeof g->name, "%s", name);
    snprintf(g->guid, sizeof g->guid, "%s", guid);
    snprintf(g->path, sizeof g->path, "%s", path);
    g->logging = loggingOn == fmi2True;
    g->error_logged = g->n_categories = g->time_known = g->setup_done = 0;
    g->phase = INSTANTIATED;
    g->last_successful = NAN;
    g->wants_to_terminate = 0;
    g->states = NULL;
    g->pool_next = NULL;
}

static void free_inner_instance(Guard *g)
{
    INNER(fmi2FreeInstance)
    if (f != NULL && g->inner != NULL) f(g->inner);
    g->magic = 0;
    free(g);
}

/* Make this copy of the library stay loaded after the host's dlclose, so that the pool
 * (fmi2FreeInstance) serves hosts that load the FMU for each instance (fmpy). */
static void keep_loaded(void)
{
    Dl_info info;
    if (dladdr((void *)&keep_loaded, &info) != 0 && info.dli_fname != NULL)
        dlopen(info.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
}

/* A pooled instance of the FMU unzipped at ``path``, reset (fmi2Reset creates a new
 * slave object), or NULL. */
static Guard *take_pooled(const char *path)
{
    Guard **link, *g = NULL;
    INNER(fmi2Reset)
    pthread_mutex_lock(&pool_lock);
    for (link = &pool; *link != NULL; link = &(*link)->pool_next) {
        if (strcmp((*link)->path, path) == 0) {
            g = *link;
            *link = g->pool_next;
            pooled--;
            break;
        }
    }
    pthread_mutex_unlock(&pool_lock);
    if (g == NULL) return NULL;
    g->error_logged = 0;
    g->host.logger = NULL; /* nothing of the reset reaches the new host */
    if (f == NULL || f(g->inner) != fmi2OK || g->error_logged) {
        free_inner_instance(g);
        return NULL;
    }
    return g;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char path[4096], location[4200], guid[128] = "";
    const char *problem, *detail = fmuResourceLocation;
    Guard *g;
    INNER(fmi2Instantiate)
    if (functions == NULL) return NULL; /* nowhere to say why */
    problem = check_resources(fmuResourceLocation, path, sizeof path);
    if (problem == NULL && !read_guid(path, guid, sizeof guid))
        problem = "cannot read the FMU's GUID (resources/cobotfmi_guid.txt) at fmuResourceLocation";
    if (problem == NULL && (problem = check_request(instanceName, fmuType, fmuGUID, guid)) != NULL)
        detail = problem == WRONG_GUID ? (fmuGUID ? fmuGUID : "(NULL)") : "";
    if (problem == NULL && f == NULL) {
        problem = "cannot load pythonfmu_export.so beside the FMU binary";
        detail = dlerror();
    }
    if (problem != NULL) {
        report(functions, instanceName && is_utf8(instanceName) ? instanceName : "?", problem, detail);
        return NULL;
    }
    pthread_mutex_lock(&pool_lock);
    if (++instantiations == 2) keep_loaded();
    pthread_mutex_unlock(&pool_lock);
    if ((g = take_pooled(path)) != NULL) {
        start_instance(g, functions, instanceName, guid, path, loggingOn);
        return g;
    }
    if ((g = (Guard *)calloc(1, sizeof *g)) == NULL) return NULL;
    start_instance(g, functions, instanceName, guid, path, loggingOn);
    snprintf(location, sizeof location, "file://%s", path);
    g->inner = f(instanceName, fmuType, fmuGUID, location, &g->own, visible, fmi2True);
    if (g->inner == NULL || g->error_logged) {
        free_inner_instance(g);
        return NULL;
    }
    return g;
}

/* -- FMU states --------------------------------------------------------------------- */

static GuardState *live_state(Guard *g, fmi2FMUstate state)
{
    GuardState *s;
    for (s = g->states; s != NULL; s = s->next)
        if ((fmi2FMUstate)s == state) return s;
    return NULL;
}

static void free_inner_state(Guard *g, fmi2FMUstate state)
{
    INNER(fmi2FreeFMUstate)
    if (f && state) f(g->inner, &state);
}

/* Wrap a new inner state into ``*target``, reusing the live state it names if any. */
static void keep_state(Guard *g, fmi2FMUstate *target, fmi2FMUstate fresh, int phase, int time_known, double time)
{
    GuardState *s = *target ? live_state(g, *target) : NULL;
    if (s != NULL) {
        free_inner_state(g, s->inner);
    } else {
        s = (GuardState *)calloc(1, sizeof *s);
        if (s == NULL) {
            free_inner_state(g, fresh);
            return;
        }
        s->magic = STATE_MAGIC;
        s->next = g->states;
        g->states = s;
    }
    s->inner = fresh;
    s->phase = phase;
    s->time_known = time_known;
    s->time = time;
    *target = (fmi2FMUstate)s;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Guard *g = guard_of(c);
    fmi2FMUstate fresh = NULL;
    fmi2Status status;
    INNER(fmi2GetFMUstate)
    if (g == NULL) return fmi2Error;
    if (state == NULL) return refuse(g, "fmi2GetFMUstate", "the FMUstate pointer is NULL");
    if (*state != NULL && live_state(g, *state) == NULL)
        return refuse(g, "fmi2GetFMUstate", "*FMUstate is neither NULL nor a live state of this instance");
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner, &fresh));
    if (status >= fmi2Error) {
        free_inner_state(g, fresh);
        return status;
    }
    keep_state(g, state, fresh, g->phase, g->time_known, g->time);
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    Guard *g = guard_of(c);
    GuardState *s;
    fmi2Status status;
    INNER(fmi2SetFMUstate)
    if (g == NULL) return fmi2Error;
    if (state == NULL) return refuse(g, "fmi2SetFMUstate", "the FMUstate is NULL");
    if ((s = live_state(g, state)) == NULL)
        return refuse(g, "fmi2SetFMUstate", "not a state of this instance, or freed already");
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner, s->inner));
    if (status < fmi2Error) {
        g->phase = s->phase;
        g->time_known = s->time_known;
        g->time = s->time;
    }
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Guard *g = guard_of(c);
    GuardState **link, *s;
    if (g == NULL) return fmi2Error;
    if (state == NULL || *state == NULL) return fmi2OK;
    for (link = &g->states; *link != NULL && (fmi2FMUstate)*link != *state; link = &(*link)->next) {
    }
    if ((s = *link) == NULL) return refuse(g, "fmi2FreeFMUstate", "not a state of this instance, or freed already");
    *link = s->next;
    free_inner_state(g, s->inner);
    s->magic = 0;
    free(s);
    *state = NULL;
    return outcome(g, fmi2OK);
}

/* Serialised form: SERIAL_TAG, uint32 length of the GUID, the GUID, int32 phase,
 * int32 time_known, double time, then pythonfmu's bytes. */
static size_t header_size(const Guard *g)
{
    return sizeof SERIAL_TAG + 4 + strlen(g->guid) + 4 + 4 + sizeof(double);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    Guard *g = guard_of(c);
    GuardState *s;
    fmi2Status status;
    INNER(fmi2SerializedFMUstateSize)
    if (g == NULL) return fmi2Error;
    if (size == NULL) return refuse(g, "fmi2SerializedFMUstateSize", "the size pointer is NULL");
    if ((s = live_state(g, state)) == NULL)
        return refuse(g, "fmi2SerializedFMUstateSize", "not a state of this instance, or freed already");
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner, s->inner, size));
    if (status < fmi2Error) *size += header_size(g);
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    Guard *g = guard_of(c);
    GuardState *s;
    size_t header, n, inner_size = 0;
    uint32_t length;
    int32_t flags[2];
    INNER(fmi2SerializeFMUstate)
    if (g == NULL) return fmi2Error;
    if ((s = live_state(g, state)) == NULL)
        return refuse(g, "fmi2SerializeFMUstate", "not a state of this instance, or freed already");
    header = header_size(g);
    {
        INNER(fmi2SerializedFMUstateSize)
        if (f == NULL || f(g->inner, s->inner, &inner_size) >= fmi2Error) return fmi2Error;
    }
    if (bytes == NULL || size != header + inner_size)
        return refuse(g, "fmi2SerializeFMUstate", "the buffer is NULL or not of the size fmi2SerializedFMUstateSize "
                      "gave (%zu bytes, got %zu)", header + inner_size, size);
    if (f == NULL) return fmi2Fatal;
    length = (uint32_t)strlen(g->guid);
    flags[0] = s->phase;
    flags[1] = s->time_known;
    n = 0;
    memcpy(bytes + n, SERIAL_TAG, sizeof SERIAL_TAG), n += sizeof SERIAL_TAG;
    memcpy(bytes + n, &length, 4), n += 4;
    memcpy(bytes + n, g->guid, length), n += length;
    memcpy(bytes + n, flags, 8), n += 8;
    memcpy(bytes + n, &s->time, sizeof(double)), n += sizeof(double);
    return outcome(g, f(g->inner, s->inner, bytes + n, inner_size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    Guard *g = guard_of(c);
    size_t header, n = sizeof SERIAL_TAG;
    uint32_t length = 0;
    int32_t flags[2];
    double time;
    fmi2FMUstate fresh = NULL;
    fmi2Status status;
    INNER(fmi2DeSerializeFMUstate)
    if (g == NULL) return fmi2Error;
    if (state == NULL) return refuse(g, "fmi2DeSerializeFMUstate", "the FMUstate pointer is NULL");
    if (*state != NULL && live_state(g, *state) == NULL)
        return refuse(g, "fmi2DeSerializeFMUstate", "*FMUstate is neither NULL nor a live state of this instance");
    header = header_size(g);
    if (bytes == NULL || size < sizeof SERIAL_TAG + 4 || memcmp(bytes, SERIAL_TAG, sizeof SERIAL_TAG) != 0)
        return refuse(g, "fmi2DeSerializeFMUstate", "the bytes are not an FMU state serialised by a cobotfmi FMU");
    memcpy(&length, bytes + n, 4), n += 4;
    if (size < header || length != strlen(g->guid) || memcmp(bytes + n, g->guid, length) != 0)
        return refuse(g, "fmi2DeSerializeFMUstate", "the state was serialised by another FMU (GUID %.*s), not by "
                      "this one (GUID %s)", (int)(length < size - n ? length : 0), bytes + n, g->guid);
    n += length;
    memcpy(flags, bytes + n, 8), n += 8;
    memcpy(&time, bytes + n, sizeof(double)), n += sizeof(double);
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner, bytes + n, size - n, &fresh));
    if (status >= fmi2Error) {
        free_inner_state(g, fresh);
        return status;
    }
    keep_state(g, state, fresh, flags[0] >= INSTANTIATED && flags[0] <= TERMINATED ? flags[0] : INSTANTIATED,
               flags[1], time);
    return status;
}

/* -- call sequence ------------------------------------------------------------------ */

static fmi2Status wrong_phase(Guard *g, const char *call, const char *expected)
{
    return refuse(g, call, "called in phase '%s'; expected %s", PHASE_NAMES[g->phase], expected);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Guard *g = guard_of(c);
    fmi2Status status;
    INNER(fmi2SetupExperiment)
    if (g == NULL) return fmi2Error;
    if (g->phase != INSTANTIATED) return wrong_phase(g, "fmi2SetupExperiment", "after fmi2Instantiate or fmi2Reset");
    if (!isfinite(startTime)) return refuse(g, "fmi2SetupExperiment", "startTime = %g; expected a finite time in s",
                                            startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return refuse(g, "fmi2SetupExperiment", "stopTime = %g; expected a time >= startTime = %g s", stopTime,
                      startTime);
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime));
    if (status < fmi2Error) {
        g->setup_done = 1;
        g->start = startTime;
    }
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Guard *g = guard_of(c);
    fmi2Status status;
    INNER(fmi2EnterInitializationMode)
    if (g == NULL) return fmi2Error;
    if (g->phase != INSTANTIATED)
        return wrong_phase(g, "fmi2EnterInitializationMode", "once, after fmi2Instantiate or fmi2Reset");
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner));
    if (status < fmi2Fatal) g->phase = INITIALIZATION; /* an error is latched by the slave */
    return status;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Guard *g = guard_of(c);
    fmi2Status status;
    INNER(fmi2ExitInitializationMode)
    if (g == NULL) return fmi2Error;
    if (g->phase != INITIALIZATION)
        return wrong_phase(g, "fmi2ExitInitializationMode", "after fmi2EnterInitializationMode");
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner));
    if (status < fmi2Fatal) { /* an error is latched by the slave: its fmi2DoStep says which */
        g->phase = STEPPING;
        g->time_known = g->setup_done;
        g->time = g->start;
    }
    return status;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Guard *g = guard_of(c);
    fmi2Status status;
    INNER(fmi2DoStep)
    if (g == NULL) return fmi2Error;
    if (g->phase != STEPPING)
        return wrong_phase(g, "fmi2DoStep", "after fmi2ExitInitializationMode and before fmi2Terminate");
    if (!isfinite(t)) return refuse(g, "fmi2DoStep", "currentCommunicationPoint = %g; expected a finite time in s", t);
    if (!(h > 0.0) || !isfinite(h) || !isfinite(t + h))
        return refuse(g, "fmi2DoStep", "communicationStepSize = %g at t = %.17g s; expected a finite step > 0 s", h, t);
    if (g->time_known && fabs(t - g->time) > 1e-9 * fmax(1.0, fabs(g->time)))
        return refuse(g, "fmi2DoStep", "currentCommunicationPoint = %.17g s, but the previous step ended at %.17g s; "
                      "expected contiguous steps (restore an FMU state to go back)", t, g->time);
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner, t, h, noSetFMUStatePriorToCurrentPoint));
    g->time_known = status <= fmi2Warning;
    g->time = t + h;
    g->last_successful = status <= fmi2Warning ? t + h : t;
    if (status > fmi2Warning) g->wants_to_terminate = 1; /* as pythonfmu: until reset */
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Guard *g = guard_of(c);
    fmi2Status status;
    INNER(fmi2Terminate)
    if (g == NULL) return fmi2Error;
    if (g->phase != STEPPING)
        return wrong_phase(g, "fmi2Terminate", "after fmi2ExitInitializationMode, once");
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner));
    if (status < fmi2Fatal) g->phase = TERMINATED;
    return status;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Guard *g = guard_of(c);
    fmi2Status status;
    INNER(fmi2Reset)
    if (g == NULL) return fmi2Error;
    if (f == NULL) return fmi2Fatal;
    status = outcome(g, f(g->inner));
    g->phase = INSTANTIATED;
    g->time_known = g->setup_done = g->wants_to_terminate = 0;
    g->last_successful = NAN;
    return status;
}

/* Frees the instance's FMU states; keeps up to POOL_SIZE instances (once this FMU was
 * instantiated twice) for the next fmi2Instantiate of it: pythonfmu 0.7.0's fmi2Instantiate leaks
 * ~2 kB per call (findClass never releases the lists and strings it makes of the slave
 * class's __mro__), its fmi2Reset nothing. */
void fmi2FreeInstance(fmi2Component c)
{
    Guard *g = guard_of(c);
    int kept = 0;
    if (g == NULL) return;
    while (g->states != NULL) {
        GuardState *s = g->states;
        g->states = s->next;
        free_inner_state(g, s->inner);
        s->magic = 0;
        free(s);
    }
    g->magic = POOLED_MAGIC;
    g->host.logger = NULL;
    pthread_mutex_lock(&pool_lock);
    if (pooled < POOL_SIZE && instantiations >= 2) {
        g->pool_next = pool;
        pool = g;
        pooled++;
        kept = 1;
    }
    pthread_mutex_unlock(&pool_lock);
    if (!kept) free_inner_instance(g);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[])
{
    Guard *g = guard_of(c);
    size_t i;
    if (g == NULL) return fmi2Error;
    if (n > 0 && categories == NULL)
        return refuse(g, "fmi2SetDebugLogging", "categories is NULL for %zu categories", n);
    if (n > MAX_CATEGORIES) return refuse(g, "fmi2SetDebugLogging", "%zu categories; at most %d", n, MAX_CATEGORIES);
    for (i = 0; i < n; i++)
        if (categories[i] == NULL) return refuse(g, "fmi2SetDebugLogging", "category %zu is NULL", i);
    g->logging = loggingOn == fmi2True;
    g->n_categories = (int)n;
    for (i = 0; i < n; i++) snprintf(g->categories[i], sizeof g->categories[i], "%s", categories[i]);
    return fmi2OK; /* pythonfmu keeps logging everything to guard_logger, which filters */
}

/* -- values ------------------------------------------------------------------------- */

#define VALUES(name, valueType)                                                                      \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, valueType v[])        \
    {                                                                                                \
        Guard *g = guard_of(c);                                                                      \
        INNER(name)                                                                                  \
        if (g == NULL) return fmi2Error;                                                             \
        if (n > 0 && (vr == NULL || v == NULL))                                                      \
            return refuse(g, #name, "NULL value reference or value array for %zu values", n);        \
        if (f == NULL) return fmi2Fatal;                                                             \
        return outcome(g, f(g->inner, vr, n, v));                                                    \
    }

VALUES(fmi2GetReal, fmi2Real)
VALUES(fmi2GetInteger, fmi2Integer)
VALUES(fmi2GetBoolean, fmi2Boolean)
VALUES(fmi2GetString, fmi2String)
VALUES(fmi2SetReal, const fmi2Real)
VALUES(fmi2SetInteger, const fmi2Integer)
VALUES(fmi2SetBoolean, const fmi2Boolean)

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    Guard *g = guard_of(c);
    size_t i;
    INNER(fmi2SetString)
    if (g == NULL) return fmi2Error;
    if (n > 0 && (vr == NULL || v == NULL))
        return refuse(g, "fmi2SetString", "NULL value reference or value array for %zu values", n);
    for (i = 0; i < n; i++) {
        if (v[i] == NULL) return refuse(g, "fmi2SetString", "value %zu (vr %u) is NULL; expected a string", i, vr[i]);
        if (!is_utf8(v[i]))
            return refuse(g, "fmi2SetString", "value %zu (vr %u) is not UTF-8; expected a UTF-8 string", i, vr[i]);
    }
    if (f == NULL) return fmi2Fatal;
    return outcome(g, f(g->inner, vr, n, v));
}

/* -- forwarded unchanged, but for the checks of the instance ------------------------ */

#define FORWARD(name, params, args)                \
    fmi2Status name params                         \
    {                                              \
        Guard *g = guard_of(c);                    \
        INNER(name)                                \
        if (g == NULL) return fmi2Error;           \
        if (f == NULL) return fmi2Fatal;           \
        return outcome(g, f args);                 \
    }

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

FORWARD(fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz,
         const fmi2Real dv[], fmi2Real dz[]), (g->inner, u, nu, z, nz, dv, dz))
FORWARD(fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], const fmi2Real v[]),
        (g->inner, vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real v[]),
        (g->inner, vr, n, order, v))
FORWARD(fmi2CancelStep, (fmi2Component c), (g->inner))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (g->inner, k, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (g->inner, k, v))

/* Answered here: pythonfmu's fmi2Reset keeps its values of the previous run, and
 * freed instances are reused through it (fmi2FreeInstance). */
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    Guard *g = guard_of(c);
    if (g == NULL) return fmi2Error;
    if (value == NULL || kind != fmi2LastSuccessfulTime)
        return refuse(g, "fmi2GetRealStatus", "expected fmi2LastSuccessfulTime and a value pointer");
    *value = g->last_successful;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    Guard *g = guard_of(c);
    if (g == NULL) return fmi2Error;
    if (value == NULL || kind != fmi2Terminated)
        return refuse(g, "fmi2GetBooleanStatus", "expected fmi2Terminated and a value pointer");
    *value = g->wants_to_terminate ? fmi2True : fmi2False;
    return fmi2OK;
}
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (g->inner, k, v))
