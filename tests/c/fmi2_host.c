/* A minimal FMI 2.0 co-simulation host for the tests: no Python in this process.
 *
 *     fmi2_host SPEC
 *
 * SPEC (text): the binary's path, the GUID, the resources URI, the step size h, the number
 * of steps n, then "in N vr..." and "out M vr...", then n lines of the N input values at
 * t_0 ... t_{n-1}. Sets row k at t_k and steps [t_k, t_k + h] (t_k = k h); prints the M
 * outputs after initialization and after every step, one line each (%.17g); exits non-zero
 * naming the call that failed.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, category ? category : "", message);
}

#define LOAD(f) f##TYPE *f = (f##TYPE *)dlsym(lib, #f); if (!f) { fprintf(stderr, "no %s\n", #f); return 3; }
#define CHECK(call) do { fmi2Status st_ = (call); if (st_ > fmi2Warning) { fprintf(stderr, "%s returned %d\n", #call, (int)st_); return 4; } } while (0)

int main(int argc, char **argv) {
    if (argc != 2) return 2;
    FILE *f = fopen(argv[1], "r");
    if (!f) return 2;
    char path[4096], guid[256], uri[4096];
    double h;
    int steps, nin, nout;
    if (fscanf(f, "%4095s %255s %4095s %lf %d in %d", path, guid, uri, &h, &steps, &nin) != 6) return 2;
    fmi2ValueReference *vin = calloc((size_t)nin + 1, sizeof *vin);
    for (int i = 0; i < nin; i++) fscanf(f, "%u", &vin[i]);
    if (fscanf(f, " out %d", &nout) != 1) return 2;
    fmi2ValueReference *vout = calloc((size_t)nout + 1, sizeof *vout);
    for (int i = 0; i < nout; i++) fscanf(f, "%u", &vout[i]);
    fmi2Real *u = calloc((size_t)nin + 1, sizeof *u), *y = calloc((size_t)nout + 1, sizeof *y);

    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 4; }
    for (int i = 0; i < nin; i++) fscanf(f, "%lf", &u[i]);
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2SetReal(c, vin, (size_t)nin, u)); /* row 0: the inputs at t0 */
    CHECK(fmi2ExitInitializationMode(c));
    for (int k = 0; k <= steps; k++) {
        if (k > 0) {                         /* row k - 1 acts on [t_{k-1}, t_k] */
            if (k > 1)
                for (int i = 0; i < nin; i++) fscanf(f, "%lf", &u[i]);
            CHECK(fmi2SetReal(c, vin, (size_t)nin, u));
            CHECK(fmi2DoStep(c, (k - 1) * h, h, fmi2True));
        }
        CHECK(fmi2GetReal(c, vout, (size_t)nout, y));
        for (int i = 0; i < nout; i++) printf(i ? ",%.17g" : "%.17g", y[i]);
        printf("\n");
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}
