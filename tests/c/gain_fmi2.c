/* A test FMU (FMI 2.0 co-simulation) with direct feedthrough, for algebraic loops:
 *   vr 1 u  Real input                     [1]
 *   vr 2 y  Real output, depends on u       y = k u + c + t (t: the FMU's time)  [1]
 *   vr 3 k  Real parameter, start 0.5       [1]
 *   vr 4 c  Real parameter, start 1         [1]
 * y is computed whenever it is read (also in Initialization Mode, from the inputs set so
 * far). It saves and restores its state (fmi2GetFMUstate / fmi2SetFMUstate), which a master
 * needs to iterate a step. Built by tests/interop_fmus.py with zig cc against fmpy's
 * headers; the functions not defined here are generated there and return fmi2Error. */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    double time, u, k, c;
    int initialized;
} State;

typedef struct {
    State s;
} Inst;

#define I ((Inst *)c)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name, (void)res, (void)cb, (void)visible, (void)logging;
    if (type != fmi2CoSimulation || strcmp(guid, "{gain-fmi2}") != 0) return NULL;
    Inst *m = calloc(1, sizeof(Inst));
    m->s.k = 0.5, m->s.c = 1.0;
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c, (void)on, (void)n, (void)cat;
    return fmi2OK;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_def, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stop_def, fmi2Real stop) {
    (void)tol_def, (void)tol, (void)stop_def, (void)stop;
    I->s.time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    I->s.initialized = 1;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    State *s = &I->s;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 1: v[i] = s->u; break;
        case 2: v[i] = s->k * s->u + s->c + s->time; break;
        case 3: v[i] = s->k; break;
        case 4: v[i] = s->c; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    State *s = &I->s;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 1) s->u = v[i];
        else if (vr[i] == 3 && !s->initialized) s->k = v[i];
        else if (vr[i] == 4 && !s->initialized) s->c = v[i];
        else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    (void)no_prior;
    I->s.time = t + h;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    State *copy = malloc(sizeof(State));
    *copy = I->s;
    *state = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    I->s = *(State *)state;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}
