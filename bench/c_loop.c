/* The pure C loop of `make bench` (bench/bench_all.py): the closed loop of
 * systems/closed_loop_native.toml on the two native FMI 2.0 binaries, with no Python in
 * the process and nothing but the FMI calls in the loop: the measuring floor the harness's
 * C loop is compared with.
 *
 *     c_loop CTRL_SO CTRL_GUID CTRL_RESOURCES PLANT_SO PLANT_GUID PLANT_RESOURCES VRS SCENARIO N RECORD [RUNS [STARTS]]
 *
 * VRS: 25 value references, comma-separated: the plant's 6 measured outputs (eps_meas,
 * theta_meas, psi_meas, eps_dot, theta_dot, psi_dot), the controller's 12 inputs (those 6,
 * then eps_ref, eps_ref_dot, eps_ref_ddot, psi_ref, psi_ref_dot, psi_ref_ddot), the
 * controller's 2 outputs (Vf, Vb) and the plant's 5 inputs (Vf, Vb, F_eps, F_theta, F_psi).
 * SCENARIO: N rows of 9 doubles (the 6 references, the 3 disturbances) at t_k = k h, the
 * scenario sampled on the step grid as the harness samples it. Each component keeps its
 * start values (the shipped `paper` set is the FMUs' defaults).
 *
 * Steps N steps of h = 0.01 s, Gauss-Seidel (controller, then plant, as `order` says),
 * checking every status; keeps the 8 exchanged values (the plant's 6 outputs, then Vf, Vb)
 * of every step in memory and writes them to RECORD (N rows of 8 doubles) after the loop.
 * Only the loop is timed (CLOCK_THREAD_CPUTIME_ID); prints "us_per_step <value>". RUNS
 * (default 1): that many runs one after another, each with both components instantiated,
 * initialized, stepped N steps, terminated and freed (the record is the last run's); the
 * value printed is their loops' CPU over all their steps (the floor of a sweep's runs).
 * STARTS: a text file of one line per run (run r reads line r, from the first again when
 * there are fewer lines than runs), what that run of a sweep sets: start values, set after
 * instantiation, before initialization, as "c:R:VR:VALUE" (controller, Real; "p" the plant;
 * "I" Integer, "B" Boolean) and scenario factors as "s:COLUMN:FACTOR" (COLUMN 0..8 of
 * SCENARIO's rows, scaled before the run's loop, outside its timing).
 * Exit 2: usage, 3: dlopen/dlsym, 4: an FMI call, 5: a file. C99, POSIX.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define H 0.01 /* [s] communication step = controller sample time (SPEC §4) */
#define N_VR 25

typedef struct {
    fmi2Component c;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_;
    fmi2SetRealTYPE *set;
    fmi2SetIntegerTYPE *set_int;
    fmi2SetBooleanTYPE *set_bool;
    fmi2GetRealTYPE *get;
    fmi2DoStepTYPE *step;
    fmi2TerminateTYPE *term;
    fmi2FreeInstanceTYPE *freei;
} Fmu;

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e;
    fprintf(stderr, "[%s %d %s] %s\n", n ? n : "", (int)s, c ? c : "", m ? m : "");
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

#define SYM(lib, f, name) \
    if (!((f) = dlsym(lib, name))) { fprintf(stderr, "%s: missing %s\n", so, name); return 3; }
#define CALL(what, call) \
    do { int st_ = (int)(call); if (st_ > fmi2Warning) { fprintf(stderr, "%s returned %d\n", what, st_); return 4; } } while (0)

#define MAX_SET 64
/* what one run sets (a line of STARTS) */
typedef struct {
    int n;
    char comp[MAX_SET], type[MAX_SET];
    fmi2ValueReference vr[MAX_SET];
    double value[MAX_SET];
    double factor[9]; /* the scenario columns' factors */
} Starts;

static int set_starts(Fmu *f, char comp, const Starts *s) {
    for (int i = 0; s && i < s->n; i++) {
        if (s->comp[i] != comp) continue;
        const fmi2ValueReference *vr = &s->vr[i];
        if (s->type[i] == 'R') {
            CALL("fmi2SetReal (start)", f->set(f->c, vr, 1, &s->value[i]));
        } else if (s->type[i] == 'I') {
            fmi2Integer x = (fmi2Integer)s->value[i];
            CALL("fmi2SetInteger (start)", f->set_int(f->c, vr, 1, &x));
        } else {
            fmi2Boolean x = s->value[i] != 0.0;
            CALL("fmi2SetBoolean (start)", f->set_bool(f->c, vr, 1, &x));
        }
    }
    return 0;
}

/* the lines of STARTS (NULL with a message on a malformed line) */
static Starts *read_starts(const char *path, long *count) {
    FILE *fp = fopen(path, "r");
    if (!fp) { fprintf(stderr, "%s: cannot open\n", path); return NULL; }
    Starts *all = NULL;
    long n = 0;
    char line[8192];
    while (fgets(line, sizeof line, fp)) {
        Starts *grown = realloc(all, (size_t)(n + 1) * sizeof *all);
        if (!grown) { fprintf(stderr, "out of memory\n"); fclose(fp); free(all); return NULL; }
        all = grown;
        Starts *s = &all[n];
        memset(s, 0, sizeof *s);
        for (int j = 0; j < 9; j++) s->factor[j] = 1.0;
        for (char *tok = strtok(line, " \n"); tok; tok = strtok(NULL, " \n")) {
            char kind = 0, type = 0;
            unsigned long vr = 0;
            double x = 0.0;
            int used = 0;
            if (sscanf(tok, "s:%lu:%lf%n", &vr, &x, &used) == 2 && tok[used] == '\0' && vr < 9) {
                s->factor[vr] = x;
            } else if (sscanf(tok, "%c:%c:%lu:%lf%n", &kind, &type, &vr, &x, &used) == 4 && tok[used] == '\0'
                       && (kind == 'c' || kind == 'p') && (type == 'R' || type == 'I' || type == 'B')
                       && s->n < MAX_SET) {
                s->comp[s->n] = kind, s->type[s->n] = type, s->vr[s->n] = (fmi2ValueReference)vr;
                s->value[s->n++] = x;
            } else {
                fprintf(stderr, "%s: line %ld: cannot read %s\n", path, n + 1, tok);
                fclose(fp);
                free(all);
                return NULL;
            }
        }
        n++;
    }
    fclose(fp);
    if (n == 0) { fprintf(stderr, "%s: no line\n", path); free(all); return NULL; }
    *count = n;
    return all;
}

static int load(Fmu *f, const char *name, const char *so, const char *guid, const char *resources,
                char comp, const Starts *starts) {
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen failed: %s\n", dlerror()); return 3; }
    fmi2InstantiateTYPE *inst;
    SYM(lib, inst, "fmi2Instantiate")
    SYM(lib, f->setup, "fmi2SetupExperiment")
    SYM(lib, f->enter, "fmi2EnterInitializationMode")
    SYM(lib, f->exit_, "fmi2ExitInitializationMode")
    SYM(lib, f->set, "fmi2SetReal")
    SYM(lib, f->set_int, "fmi2SetInteger")
    SYM(lib, f->set_bool, "fmi2SetBoolean")
    SYM(lib, f->get, "fmi2GetReal")
    SYM(lib, f->step, "fmi2DoStep")
    SYM(lib, f->term, "fmi2Terminate")
    SYM(lib, f->freei, "fmi2FreeInstance")
    f->c = inst(name, fmi2CoSimulation, guid, resources, &CALLBACKS, fmi2False, fmi2False);
    if (!f->c) { fprintf(stderr, "%s: fmi2Instantiate returned NULL\n", so); return 4; }
    if (set_starts(f, comp, starts)) return 4;
    CALL("fmi2SetupExperiment", f->setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CALL("fmi2EnterInitializationMode", f->enter(f->c));
    CALL("fmi2ExitInitializationMode", f->exit_(f->c));
    return 0;
}

static int parse_vrs(const char *text, fmi2ValueReference *vr) {
    char *end = NULL;
    for (int i = 0; i < N_VR; i++) {
        vr[i] = (fmi2ValueReference)strtoul(text, &end, 10);
        if (end == text || (*end != ',' && *end != '\0')) return 0;
        text = *end ? end + 1 : end;
    }
    return *end == '\0';
}

static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    if (argc < 11 || argc > 13) { fprintf(stderr, "usage: see bench/c_loop.c\n"); return 2; }
    long runs = argc >= 12 ? strtol(argv[11], NULL, 10) : 1;
    long n_starts = 0;
    Starts *starts = argc == 13 ? read_starts(argv[12], &n_starts) : NULL;
    if (argc == 13 && !starts) return 5;
    if (runs <= 0) { fprintf(stderr, "RUNS: expected a positive run count\n"); return 2; }
    fmi2ValueReference vr[N_VR];
    if (!parse_vrs(argv[7], vr)) { fprintf(stderr, "VRS: expected %d value references\n", N_VR); return 2; }
    long n = strtol(argv[9], NULL, 10);
    if (n <= 0) { fprintf(stderr, "N: expected a positive step count\n"); return 2; }
    const fmi2ValueReference *p_out = vr, *c_in = vr + 6, *c_out = vr + 18, *p_in = vr + 20;
    double *scen = malloc((size_t)n * 9 * sizeof(double));
    double *rec = malloc((size_t)n * 8 * sizeof(double));
    double *scaled = starts ? malloc((size_t)n * 9 * sizeof(double)) : NULL;
    if (!scen || !rec || (starts && !scaled)) { fprintf(stderr, "out of memory\n"); return 5; }
    FILE *fp = fopen(argv[8], "rb");
    if (!fp || fread(scen, sizeof(double), (size_t)n * 9, fp) != (size_t)n * 9) {
        fprintf(stderr, "%s: expected %ld rows of 9 doubles\n", argv[8], n);
        return 5;
    }
    fclose(fp);
    double cpu = 0.0;
    for (long run = 0; run < runs; run++) {
        Fmu ctrl, plant;
        const Starts *mine = starts ? &starts[run % n_starts] : NULL;
        int rc = load(&ctrl, "controller", argv[1], argv[2], argv[3], 'c', mine);
        if (!rc) rc = load(&plant, "plant", argv[4], argv[5], argv[6], 'p', mine);
        if (rc) return rc;
        const double *rows = scen;
        if (mine) { /* the run's scenario: its columns times their factors */
            for (long i = 0; i < n * 9; i++) scaled[i] = scen[i] * mine->factor[i % 9];
            rows = scaled;
        }
        double y[6], cin[12], u[2], pin[5];
        CALL("plant fmi2GetReal", plant.get(plant.c, p_out, 6, y));
        double t0 = cpu_now();
        for (long k = 0; k < n; k++) {
            double t = (double)k * H;
            const double *row = rows + k * 9;
            memcpy(cin, y, sizeof y);
            memcpy(cin + 6, row, 6 * sizeof(double));
            CALL("controller fmi2SetReal", ctrl.set(ctrl.c, c_in, 12, cin));
            CALL("controller fmi2DoStep", ctrl.step(ctrl.c, t, H, fmi2True));
            CALL("controller fmi2GetReal", ctrl.get(ctrl.c, c_out, 2, u));
            pin[0] = u[0], pin[1] = u[1];
            memcpy(pin + 2, row + 6, 3 * sizeof(double));
            CALL("plant fmi2SetReal", plant.set(plant.c, p_in, 5, pin));
            CALL("plant fmi2DoStep", plant.step(plant.c, t, H, fmi2True));
            CALL("plant fmi2GetReal", plant.get(plant.c, p_out, 6, y));
            double *r = rec + k * 8;
            memcpy(r, y, sizeof y);
            r[6] = u[0], r[7] = u[1];
        }
        cpu += cpu_now() - t0;
        CALL("controller fmi2Terminate", ctrl.term(ctrl.c));
        CALL("plant fmi2Terminate", plant.term(plant.c));
        ctrl.freei(ctrl.c);
        plant.freei(plant.c);
    }
    fp = fopen(argv[10], "wb");
    if (!fp || fwrite(rec, sizeof(double), (size_t)n * 8, fp) != (size_t)n * 8) {
        fprintf(stderr, "%s: cannot write the record\n", argv[10]);
        return 5;
    }
    fclose(fp);
    printf("us_per_step %.6f\n", cpu * 1e6 / ((double)n * (double)runs));
    return 0;
}
