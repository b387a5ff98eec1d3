/* A test FMU (FMI 3.0 co-simulation) with an input and an output of every FMI 3.0 value type.
 * Value references: inputs 1..12, outputs 21..32 in the order Float32, Float64, Int8, UInt8,
 * Int16, UInt16, Int32, UInt32, Int64, UInt64, Boolean, Enumeration (Int64, items 1..3);
 * outputs 33 String and 34 Binary; vr 0 is time. Each doStep (n counts them, from 1) sets
 *   floats:   y = u * 0.5 + n          integers: y = u + n (wrapping in its type)
 *   Boolean:  y = u xor (n odd)        Enumeration: y = u
 *   String:   "step <n>"              Binary: the bytes n, n + 1, n + 2
 * Built by tests/interop_fmus.py with zig cc against fmpy's FMI headers; the functions not
 * defined here are generated there and return fmi3Error. */
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

enum { K_NONE, K_F32, K_F64, K_I8, K_U8, K_I16, K_U16, K_I32, K_U32, K_I64, K_U64, K_BOOL, K_ENUM };

typedef union {
    float f32;
    double f64;
    int8_t i8;
    uint8_t u8;
    int16_t i16;
    uint16_t u16;
    int32_t i32;
    uint32_t u32;
    int64_t i64;
    uint64_t u64;
    bool b;
} Value;

#define NV 35
typedef struct {
    Value v[NV];
    double time;
    int64_t n;
    char text[32];
    uint8_t bytes[3];
    int initialized;
} Inst;

#define I ((Inst *)instance)

static int kind_of(fmi3ValueReference vr) {
    if (vr >= 1 && vr <= 12) return (int)vr;
    if (vr >= 21 && vr <= 32) return (int)vr - 20;
    return K_NONE;
}

static void compute(Inst *m) {
    Value *v = m->v;
    int64_t n = m->n;
    v[21].f32 = v[1].f32 * 0.5f + (float)n;
    v[22].f64 = v[2].f64 * 0.5 + (double)n;
    v[23].i8 = (int8_t)(uint8_t)((uint8_t)v[3].i8 + (uint8_t)n);
    v[24].u8 = (uint8_t)(v[4].u8 + (uint8_t)n);
    v[25].i16 = (int16_t)(uint16_t)((uint16_t)v[5].i16 + (uint16_t)n);
    v[26].u16 = (uint16_t)(v[6].u16 + (uint16_t)n);
    v[27].i32 = (int32_t)(uint32_t)((uint32_t)v[7].i32 + (uint32_t)n);
    v[28].u32 = v[8].u32 + (uint32_t)n;
    v[29].i64 = (int64_t)((uint64_t)v[9].i64 + (uint64_t)n);
    v[30].u64 = v[10].u64 + (uint64_t)n;
    v[31].b = v[11].b != (n % 2 == 1);
    v[32].i64 = v[12].i64;
    snprintf(m->text, sizeof m->text, "step %lld", (long long)n);
    for (int i = 0; i < 3; i++) m->bytes[i] = (uint8_t)(n + i);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean event_mode, fmi3Boolean early,
                                         const fmi3ValueReference req[], size_t n_req,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
                                         fmi3IntermediateUpdateCallback update) {
    (void)name, (void)res, (void)visible, (void)logging, (void)event_mode, (void)early, (void)req;
    (void)n_req, (void)env, (void)logger, (void)update;
    if (strcmp(token, "{alltypes-fmi3}") != 0) return NULL;
    Inst *m = calloc(1, sizeof(Inst));
    m->v[12].i64 = 1;
    compute(m);
    return m;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)instance, (void)on, (void)n, (void)cat;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tol_def, fmi3Float64 tol,
                                       fmi3Float64 t0, fmi3Boolean stop_def, fmi3Float64 stop) {
    (void)tol_def, (void)tol, (void)stop_def, (void)stop;
    I->time = t0;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    compute(I);
    I->initialized = 1;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior,
                      fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    (void)no_prior;
    I->n += 1;
    I->time = t + h;
    compute(I);
    *event = fmi3False, *terminate = fmi3False, *early = fmi3False, *last = I->time;
    return fmi3OK;
}

/* one getter and one setter per type: the value references of that type only */
#define ACCESS(Name, CType, field, K)                                                                  \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, CType v[], \
                             size_t nv) {                                                              \
        if (nv != n) return fmi3Error;                                                                 \
        for (size_t i = 0; i < n; i++) {                                                               \
            if (vr[i] >= NV || kind_of(vr[i]) != K) return fmi3Error;                                  \
            v[i] = I->v[vr[i]].field;                                                                  \
        }                                                                                              \
        return fmi3OK;                                                                                 \
    }                                                                                                  \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,            \
                             const CType v[], size_t nv) {                                             \
        if (nv != n) return fmi3Error;                                                                 \
        for (size_t i = 0; i < n; i++) {                                                               \
            if (vr[i] > 12 || kind_of(vr[i]) != K) return fmi3Error;                                   \
            I->v[vr[i]].field = v[i];                                                                  \
        }                                                                                              \
        return fmi3OK;                                                                                 \
    }

ACCESS(Float32, fmi3Float32, f32, K_F32)
ACCESS(Int8, fmi3Int8, i8, K_I8)
ACCESS(UInt8, fmi3UInt8, u8, K_U8)
ACCESS(Int16, fmi3Int16, i16, K_I16)
ACCESS(UInt16, fmi3UInt16, u16, K_U16)
ACCESS(Int32, fmi3Int32, i32, K_I32)
ACCESS(UInt32, fmi3UInt32, u32, K_U32)
ACCESS(UInt64, fmi3UInt64, u64, K_U64)
ACCESS(Boolean, fmi3Boolean, b, K_BOOL)

/* Float64 also serves time (vr 0); Int64 serves Int64 and the Enumeration */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[],
                          size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 0) v[i] = I->time;
        else if (vr[i] < NV && kind_of(vr[i]) == K_F64) v[i] = I->v[vr[i]].f64;
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] > 12 || kind_of(vr[i]) != K_F64) return fmi3Error;
        I->v[vr[i]].f64 = v[i];
    }
    return fmi3OK;
}
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Int64 v[],
                        size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        int k = vr[i] < NV ? kind_of(vr[i]) : K_NONE;
        if (k != K_I64 && k != K_ENUM) return fmi3Error;
        v[i] = I->v[vr[i]].i64;
    }
    return fmi3OK;
}
fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Int64 v[],
                        size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        int k = vr[i] <= 12 ? kind_of(vr[i]) : K_NONE;
        if (k != K_I64 && k != K_ENUM) return fmi3Error;
        if (k == K_ENUM && (v[i] < 1 || v[i] > 3)) return fmi3Error;
        I->v[vr[i]].i64 = v[i];
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3String v[],
                         size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 33) return fmi3Error;
        v[i] = I->text;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, size_t sizes[],
                         fmi3Binary v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 34) return fmi3Error;
        sizes[i] = 3;
        v[i] = I->bytes;
    }
    return fmi3OK;
}
