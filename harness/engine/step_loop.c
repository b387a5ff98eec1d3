/* The stepping loop of helicosim's engine in C: the same schedule as engine/schedule.py
 * (Gauss-Seidel in the declared order, or Jacobi), the same input filling (scenario rows
 * converted beforehand, identity copies, gain * output + offset) and the same record
 * rows, without a Python call per FMI call. The harness compiles it with zig cc on first
 * use (helicosim.harness.engine.fastloop) and hands it the FMUs' function pointers, the port
 * groups' value-reference and value arrays and the record (the whole record, or a buffer of
 * rows from row0 on that Python empties between calls), all owned by Python.
 *
 * loop_run(L, k0, k1) steps k0 .. k1-1 and returns the number of steps it completed. It
 * stops early, with L->stop_* naming the component, the call and the status, on any
 * status above Warning, right after an FMI 3.0 doStep that set terminateSimulation (at any
 * status: the caller finishes that step and ends the run), and after a whole step in
 * which a doStep returned Warning (so the caller logs it and resumes). C99, no dependency.
 */
#include <stddef.h>
#include <stdint.h>

/* value element kinds: Real, Integer (int32), FMI 2.0 Boolean (int), FMI 3.0 Boolean (uint8),
 * then FMI 3.0's other numeric types (Enumeration travels as Int64) */
enum {
    E_DOUBLE = 0, E_INT32 = 1, E_BOOL_INT = 2, E_BOOL_BYTE = 3, E_FLOAT = 4, E_INT8 = 5, E_UINT8 = 6,
    E_INT16 = 7, E_UINT16 = 8, E_UINT32 = 9, E_INT64 = 10, E_UINT64 = 11
};

typedef struct {
    int32_t i;        /* index in the destination group's values */
    int32_t src_elem; /* element kind of the source output group */
    const void *src;  /* the source output group's values */
    int32_t j;        /* index there */
    int32_t scaled;   /* 1: gain * x + offset (Real), 0: copied */
    double gain, offset;
} Link;

typedef struct {
    int32_t elem, n;
    const uint32_t *vr;
    void *val;
    void *fn;             /* fmi2Set* / fmi3Set* (inputs) or fmi2Get* / fmi3Get* (outputs) */
    int32_t n_scen;       /* inputs: the first n_scen values come from the scenario */
    const double *scen;   /* inputs: row k of n_scen values at scen + (k - scen_row0) * n_scen */
    int32_t n_links;
    const Link *links;
    int32_t record_at;    /* outputs: first record column */
} Group;

typedef struct {
    int32_t version; /* 2 or 3 */
    void *component;
    void *do_step;
    int32_t n_in, n_out;
    Group *in, *out;
} Comp;

typedef struct {
    int32_t n_comp;
    Comp *comps; /* in stepping order */
    int32_t jacobi;
    double t0, h;
    double *record; /* rows x n_cols: record row k + 1, written after step k, at row k + 1 - row0 */
    int32_t n_cols;
    int64_t row0; /* the record row of record[0] (a streamed record's buffer starts there) */
    int64_t scen_row0; /* the step of each input group's first scenario row (a window of them) */
    /* why the loop stopped early: component index, call (0 set, 1 doStep, 2 get), group, status */
    int32_t stop_comp, stop_call, stop_group, stop_status;
    /* FMI 3.0 doStep that stopped the loop: terminateSimulation, earlyReturn, lastSuccessfulTime */
    int32_t stop_terminate, stop_early;
    double stop_time;
} Loop;

typedef int (*Fn2)(void *, const uint32_t *, size_t, void *);
typedef int (*Fn3)(void *, const uint32_t *, size_t, void *, size_t);
typedef int (*Step2)(void *, double, double, int);
typedef int (*Step3)(void *, double, double, _Bool, _Bool *, _Bool *, _Bool *, double *);

static double read_as_double(int elem, const void *p, int j) {
    switch (elem) {
    case E_DOUBLE: return ((const double *)p)[j];
    case E_INT32: return (double)((const int32_t *)p)[j];
    case E_BOOL_INT: return ((const int32_t *)p)[j] != 0 ? 1.0 : 0.0;
    case E_FLOAT: return (double)((const float *)p)[j];
    case E_INT8: return (double)((const int8_t *)p)[j];
    case E_UINT8: return (double)((const uint8_t *)p)[j];
    case E_INT16: return (double)((const int16_t *)p)[j];
    case E_UINT16: return (double)((const uint16_t *)p)[j];
    case E_UINT32: return (double)((const uint32_t *)p)[j];
    case E_INT64: return (double)((const int64_t *)p)[j];
    case E_UINT64: return (double)((const uint64_t *)p)[j];
    default: return ((const uint8_t *)p)[j] != 0 ? 1.0 : 0.0;
    }
}

static void write_double(int elem, void *p, int i, double x) {
    switch (elem) {
    case E_DOUBLE: ((double *)p)[i] = x; break;
    case E_INT32: ((int32_t *)p)[i] = (int32_t)x; break;
    case E_BOOL_INT: ((int32_t *)p)[i] = x != 0.0; break;
    case E_FLOAT: ((float *)p)[i] = (float)x; break;
    case E_INT8: ((int8_t *)p)[i] = (int8_t)x; break;
    case E_UINT8: ((uint8_t *)p)[i] = (uint8_t)x; break;
    case E_INT16: ((int16_t *)p)[i] = (int16_t)x; break;
    case E_UINT16: ((uint16_t *)p)[i] = (uint16_t)x; break;
    case E_UINT32: ((uint32_t *)p)[i] = (uint32_t)x; break;
    case E_INT64: ((int64_t *)p)[i] = (int64_t)x; break;
    case E_UINT64: ((uint64_t *)p)[i] = (uint64_t)x; break;
    default: ((uint8_t *)p)[i] = x != 0.0; break;
    }
}

/* a connection between groups of one element kind: the value itself, not through a double
 * (64-bit integers keep every bit) */
static void copy_same(int elem, void *dst, int i, const void *src, int j) {
    switch (elem) {
    case E_INT64: ((int64_t *)dst)[i] = ((const int64_t *)src)[j]; break;
    case E_UINT64: ((uint64_t *)dst)[i] = ((const uint64_t *)src)[j]; break;
    default: write_double(elem, dst, i, read_as_double(elem, src, j)); break;
    }
}

static int call_group(const Comp *c, const Group *g) {
    if (c->version == 3) return ((Fn3)g->fn)(c->component, g->vr, (size_t)g->n, g->val, (size_t)g->n);
    return ((Fn2)g->fn)(c->component, g->vr, (size_t)g->n, g->val);
}

static int push(Loop *L, int ci, int64_t k) {
    const Comp *c = &L->comps[ci];
    for (int gi = 0; gi < c->n_in; gi++) {
        const Group *g = &c->in[gi];
        const double *row = g->scen + (k - L->scen_row0) * g->n_scen;
        if (g->elem == E_DOUBLE) { /* Real inputs: the row's doubles as they are */
            double *v = (double *)g->val;
            for (int i = 0; i < g->n_scen; i++) v[i] = row[i];
        } else {
            for (int i = 0; i < g->n_scen; i++) write_double(g->elem, g->val, i, row[i]);
        }
        for (int l = 0; l < g->n_links; l++) {
            const Link *ln = &g->links[l];
            if (ln->scaled) {
                double x = ((const double *)ln->src)[ln->j];
                ((double *)g->val)[ln->i] = ln->gain * x + ln->offset;
            } else if (g->elem == E_DOUBLE && ln->src_elem == E_DOUBLE) {
                ((double *)g->val)[ln->i] = ((const double *)ln->src)[ln->j];
            } else if (g->elem == ln->src_elem) {
                copy_same(g->elem, g->val, ln->i, ln->src, ln->j);
            } else {
                write_double(g->elem, g->val, ln->i, read_as_double(ln->src_elem, ln->src, ln->j));
            }
        }
        int st = call_group(c, g);
        if (st > 1) {
            L->stop_comp = ci, L->stop_call = 0, L->stop_group = gi, L->stop_status = st;
            return 0;
        }
    }
    return 1;
}

static int pull(Loop *L, int ci) {
    const Comp *c = &L->comps[ci];
    for (int gi = 0; gi < c->n_out; gi++) {
        int st = call_group(c, &c->out[gi]);
        if (st > 1) {
            L->stop_comp = ci, L->stop_call = 2, L->stop_group = gi, L->stop_status = st;
            return 0;
        }
    }
    return 1;
}

/* doStep: 0 OK, 1 Warning (go on), else stop */
static int step(Loop *L, int ci, double t, int *warned) {
    const Comp *c = &L->comps[ci];
    int st;
    _Bool event = 0, terminate = 0, early = 0;
    double last = 0.0;
    if (c->version == 3) {
        st = ((Step3)c->do_step)(c->component, t, L->h, 1, &event, &terminate, &early, &last);
    } else {
        st = ((Step2)c->do_step)(c->component, t, L->h, 1);
    }
    if (st == 1 && !*warned) {
        *warned = 1;
        L->stop_comp = ci, L->stop_call = 1, L->stop_group = -1, L->stop_status = 1;
    }
    if (st > 1 || terminate) {
        /* FMI 3.0: the flags of this doStep; FMI 2.0: the caller asks fmi2GetBooleanStatus */
        L->stop_comp = ci, L->stop_call = 1, L->stop_group = -1, L->stop_status = st;
        L->stop_terminate = terminate, L->stop_early = early, L->stop_time = last;
        return 0;
    }
    return 1;
}

static void record(Loop *L, int64_t row) {
    double *r = L->record + (row - L->row0) * L->n_cols;
    for (int ci = 0; ci < L->n_comp; ci++) {
        const Comp *c = &L->comps[ci];
        for (int gi = 0; gi < c->n_out; gi++) {
            const Group *g = &c->out[gi];
            if (g->elem == E_DOUBLE) { /* Real outputs: their doubles as they are */
                const double *v = (const double *)g->val;
                for (int i = 0; i < g->n; i++) r[g->record_at + i] = v[i];
            } else {
                for (int i = 0; i < g->n; i++) r[g->record_at + i] = read_as_double(g->elem, g->val, i);
            }
        }
    }
}

int64_t loop_run(Loop *L, int64_t k0, int64_t k1) {
    L->stop_comp = L->stop_call = L->stop_group = -1;
    L->stop_status = L->stop_terminate = L->stop_early = 0;
    L->stop_time = 0.0;
    for (int64_t k = k0; k < k1; k++) {
        double t = L->t0 + (double)k * L->h;
        int warned = 0;
        if (L->jacobi)
            for (int ci = 0; ci < L->n_comp; ci++)
                if (!push(L, ci, k)) return k - k0;
        for (int ci = 0; ci < L->n_comp; ci++) {
            if (!L->jacobi && !push(L, ci, k)) return k - k0;
            if (!step(L, ci, t, &warned)) return k - k0;
            if (!L->jacobi && !pull(L, ci)) return k - k0;
        }
        if (L->jacobi)
            for (int ci = 0; ci < L->n_comp; ci++)
                if (!pull(L, ci)) return k - k0;
        record(L, k + 1);
        if (warned) return k + 1 - k0; /* the caller logs the warning and resumes */
    }
    return k1 - k0;
}
