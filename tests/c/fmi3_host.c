/* A minimal FMI 3.0 co-simulation host for the tests: no Python in this process.
 *
 *     fmi3_host SPEC
 *
 * SPEC as for fmi2_host.c (the second line is the instantiation token, the third the
 * resources path). Sets row k at t_k and steps [t_k, t_k + h] (t_k = k h); prints the M
 * Float64 outputs after initialization and after every step (%.17g); exits non-zero naming
 * the call that failed.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category ? category : "", message);
}

#define LOAD(f) f##TYPE *f = (f##TYPE *)dlsym(lib, #f); if (!f) { fprintf(stderr, "no %s\n", #f); return 3; }
#define CHECK(call) do { fmi3Status st_ = (call); if (st_ > fmi3Warning) { fprintf(stderr, "%s returned %d\n", #call, (int)st_); return 4; } } while (0)

int main(int argc, char **argv) {
    if (argc != 2) return 2;
    FILE *f = fopen(argv[1], "r");
    if (!f) return 2;
    char path[4096], token[256], resources[4096];
    double h;
    int steps, nin, nout;
    if (fscanf(f, "%4095s %255s %4095s %lf %d in %d", path, token, resources, &h, &steps, &nin) != 6) return 2;
    fmi3ValueReference *vin = calloc((size_t)nin + 1, sizeof *vin);
    for (int i = 0; i < nin; i++) if (fscanf(f, "%u", &vin[i]) != 1) return 2;
    if (fscanf(f, " out %d", &nout) != 1) return 2;
    fmi3ValueReference *vout = calloc((size_t)nout + 1, sizeof *vout);
    for (int i = 0; i < nout; i++) if (fscanf(f, "%u", &vout[i]) != 1) return 2;
    fmi3Float64 *u = calloc((size_t)nin + 1, sizeof *u), *y = calloc((size_t)nout + 1, sizeof *y);

    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3EnterInitializationMode) LOAD(fmi3ExitInitializationMode)
    LOAD(fmi3SetFloat64) LOAD(fmi3GetFloat64) LOAD(fmi3DoStep) LOAD(fmi3Terminate) LOAD(fmi3FreeInstance)
    fmi3Instance c = fmi3InstantiateCoSimulation("host", token, resources, fmi3False, fmi3False, fmi3False,
                                                 fmi3False, NULL, 0, NULL, logger, NULL);
    if (!c) { fprintf(stderr, "fmi3InstantiateCoSimulation failed\n"); return 4; }
    for (int i = 0; i < nin; i++) if (fscanf(f, "%lf", &u[i]) != 1) return 2;
    CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    CHECK(fmi3SetFloat64(c, vin, (size_t)nin, u, (size_t)nin)); /* row 0: the inputs at t0 */
    CHECK(fmi3ExitInitializationMode(c));
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    for (int k = 0; k <= steps; k++) {
        if (k > 0) { /* row k - 1 acts on [t_{k-1}, t_k] */
            if (k > 1)
                for (int i = 0; i < nin; i++) if (fscanf(f, "%lf", &u[i]) != 1) return 2;
            CHECK(fmi3SetFloat64(c, vin, (size_t)nin, u, (size_t)nin));
            CHECK(fmi3DoStep(c, (k - 1) * h, h, fmi3True, &event, &terminate, &early, &last));
        }
        CHECK(fmi3GetFloat64(c, vout, (size_t)nout, y, (size_t)nout));
        for (int i = 0; i < nout; i++) printf(i ? ",%.17g" : "%.17g", y[i]);
        printf("\n");
    }
    CHECK(fmi3Terminate(c));
    fmi3FreeInstance(c);
    return 0;
}
