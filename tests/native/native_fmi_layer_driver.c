/* native_fmi_layer_driver.c - drives one native FMU's FMI layer through its misuse
 * paths in C, for valgrind (tests/native/test_native_state.py): deserialisation of
 * every truncation and of every single-byte corruption of a valid state, states
 * reused and freed, refused setters, a model error, fmi2Reset, several instances.
 *
 * usage: driver LIBRARY GUID STRING_VR STRING_VALUE   (STRING_VR "-": set no string)
 * Prints "accepted N rejected M" for the mutated states and exits 0 when every FMI
 * call returned what it must; any other exit status names the failed check.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) { (void)e; (void)n; (void)s; (void)c; (void)m; }

#define CHECK(code, condition) do { if (!(condition)) { fprintf(stderr, "check %d failed: %s\n", \
    (code), #condition); return (code); } } while (0)

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component a, b;
    fmi2FMUstate state = NULL, other = NULL;
    fmi2ValueReference string_vr, bad_vr = 999999u;
    fmi2String value;
    size_t size;
    unsigned char *bytes, *copy;
    long accepted = 0, rejected = 0;
    double nan_value = NAN;
    if (argc != 5) return 2;
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) { fprintf(stderr, "%s\n", dlerror()); return 2; }
#define F(name) fmi2##name##TYPE *name = (fmi2##name##TYPE *)dlsym(lib, "fmi2" #name)
    F(Instantiate); F(SetupExperiment); F(EnterInitializationMode); F(ExitInitializationMode);
    F(SetReal); F(GetReal); F(SetString); F(DoStep); F(FreeInstance); F(Reset); F(Terminate);
    F(GetFMUstate); F(SetFMUstate); F(FreeFMUstate); F(SerializedFMUstateSize);
    F(SerializeFMUstate); F(DeSerializeFMUstate);
    string_vr = (fmi2ValueReference)strtoul(argv[3], NULL, 10);
    value = argv[4];

    a = Instantiate("a", fmi2CoSimulation, argv[2], NULL, &cb, 0, 1);
    b = Instantiate("b", fmi2CoSimulation, argv[2], "file:/nowhere", &cb, 0, 0);
    CHECK(10, a != NULL && b != NULL);
    CHECK(11, Instantiate("c", fmi2CoSimulation, "{wrong}", NULL, &cb, 0, 0) == NULL);
    CHECK(12, SetupExperiment(a, 0, 0.0, 0.0, 0, 0.0) == fmi2OK);
    CHECK(13, argv[3][0] == '-' || SetString(a, &string_vr, 1, &value) == fmi2OK);
    CHECK(14, SetReal(a, &bad_vr, 1, &nan_value) == fmi2Error);
    CHECK(15, EnterInitializationMode(a) == fmi2OK && ExitInitializationMode(a) == fmi2OK);
    CHECK(16, DoStep(a, 0.0, 0.001, fmi2True) == fmi2OK && DoStep(a, 0.001, 0.001, fmi2True) == fmi2OK);
    CHECK(17, DoStep(a, 0.0, 0.001, fmi2True) == fmi2Error);
    CHECK(18, GetFMUstate(a, &state) == fmi2OK && GetFMUstate(a, &state) == fmi2OK);
    CHECK(19, SerializedFMUstateSize(a, state, &size) == fmi2OK && size > 0);
    bytes = (unsigned char *)malloc(size);
    copy = (unsigned char *)malloc(size);
    CHECK(20, SerializeFMUstate(a, state, (fmi2Byte *)bytes, size) == fmi2OK);
    CHECK(21, SerializeFMUstate(a, state, (fmi2Byte *)bytes, size - 1) == fmi2Error);
    for (size_t n = 0; n < size; n++) {             /* every truncation */
        memcpy(copy, bytes, n);
        if (DeSerializeFMUstate(b, (fmi2Byte *)copy, n, &other) == fmi2OK) accepted++;
        else rejected++;
    }
    for (size_t i = 0; i < size; i++) {             /* every single-byte corruption */
        memcpy(copy, bytes, size);
        copy[i] ^= 0x5a;
        if (DeSerializeFMUstate(b, (fmi2Byte *)copy, size, &other) == fmi2OK) accepted++;
        else rejected++;
    }
    CHECK(22, other == NULL);                       /* nothing mutated was accepted */
    CHECK(23, DeSerializeFMUstate(b, (fmi2Byte *)bytes, size, &other) == fmi2OK);
    {
        fmi2FMUstate before = other;                /* into an existing state: in place */
        CHECK(24, DeSerializeFMUstate(b, (fmi2Byte *)bytes, size, &other) == fmi2OK && other == before);
    }
    CHECK(25, SetFMUstate(b, other) == fmi2OK);     /* b: a's state, in another instance */
    CHECK(26, DoStep(b, 0.002, 0.001, fmi2True) == fmi2OK);
    CHECK(27, DoStep(a, 0.002, 0.001, fmi2True) == fmi2OK);
    {
        fmi2ValueReference vr0 = 0;
        double xa, xb;
        /* vr 0 is a Real parameter in every cobot and controller FMU; the operator's is a String */
        if (GetReal(a, &vr0, 1, &xa) == fmi2OK) {
            CHECK(28, GetReal(b, &vr0, 1, &xb) == fmi2OK && xa == xb);
        }
    }
    CHECK(29, FreeFMUstate(a, &state) == fmi2OK && state == NULL);
    CHECK(30, FreeFMUstate(b, &other) == fmi2OK && other == NULL);
    CHECK(31, Terminate(a) == fmi2OK && Reset(a) == fmi2OK);
    CHECK(32, SetupExperiment(a, 0, 0.0, 0.0, 0, 0.0) == fmi2OK);
    CHECK(33, EnterInitializationMode(a) == fmi2OK && ExitInitializationMode(a) == fmi2OK);
    CHECK(34, DoStep(a, 0.0, 0.001, fmi2True) == fmi2OK);
    CHECK(35, Reset(b) == fmi2OK);
    FreeInstance(a);
    FreeInstance(b);
    free(bytes);
    free(copy);
    dlclose(lib);
    printf("accepted %ld rejected %ld\n", accepted, rejected);
    return 0;
}
