/* Heli3Dof in C: the Quanser 3-DOF tandem helicopter, the twin of helicosim.core.plant
 * (HeliPlant) and of the facade plant_fmu/heli3dof.py.
 *
 *   J_eps   eps''   = -G cos(eps) + L_a cos(theta) u1 + F_eps - r_eps eps'                    (2)
 *   J_theta theta'' =  L_h u2 + F_theta - r_theta theta' - M_h g d_theta cos(eps) sin(theta)  (3)
 *   J_psi   psi''   =  L_a cos(eps) sin(theta) u1 + F_psi - r_psi psi'                        (4)
 *   u1 = F_f + F_b,  u2 = F_f - F_b                                                            (5)
 *   F  = K_F V (1), or F = K_F2 V|V| with the quadratic map;  G = g (M_h L_a - M_w L_w)
 *
 * State x = (eps, eps', theta, theta', psi, psi', V_f motor, V_b motor) [rad, rad/s, V];
 * hard stops, voltage saturation, motor lag tau_m, thrust mismatch, friction, pendulum
 * offset and encoder quantization as in the Python model. Each communication step is RK4
 * substeps of at most h_int. Every expression is written in the operation order of the
 * Python code, so that, compiled without contraction (-ffp-contract=off) or fast-math, it
 * gives the same numbers.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#define PI 3.141592653589793
#define TWO_PI (2.0 * PI)

typedef struct {
    /* parameters [SI units, see fmu_config.h] */
    double K_F, K_F2, thrust_ratio_b, g, M_h, M_w, L_a, L_w, L_h, J_eps, J_theta, J_psi, V_max;
    double eps_min, eps_max, theta_min, theta_max, r_eps, r_theta, r_psi, d_theta, tau_m, h_int;
    double eps0, theta0, psi0;
    int encoder_counts_eps, encoder_counts_theta, encoder_counts_psi;
    /* derived: -G [N.m], M_h g d_theta [N.m] */
    double mG, pend;
    /* the state and the held inputs [V, N.m] */
    double x[8];
    double Vf, Vb, F_eps, F_theta, F_psi;
} ModelState;

size_t model_state_size(void) { return sizeof(ModelState); }

static double saturate(double value, double limit) {
    return value > limit ? limit : (value < -limit ? -limit : value);
}

/* Encoder reading of an angle [rad]: the nearest multiple of 2 pi / counts; 0 = ideal. */
static double quantize(double angle, int counts) {
    if (counts <= 0) return angle;
    double q = TWO_PI / (double)counts;
    return q * floor(angle / q + 0.5);
}

#define MAX_SUBSTEPS 100000 /* plant.py MAX_SUBSTEPS */
#define FAIL(...) do { snprintf(msg, MODEL_MSG_SIZE, __VA_ARGS__); return 1; } while (0)

int model_setup(void *state, const double *v, char *msg) {
    ModelState *m = (ModelState *)state;
    memset(m, 0, sizeof *m);
#define P(name) m->name = v[VR_##name]
    P(K_F); P(K_F2); P(thrust_ratio_b); P(g); P(M_h); P(M_w); P(L_a); P(L_w); P(L_h); P(J_eps);
    P(J_theta); P(J_psi); P(V_max); P(eps_min); P(eps_max); P(theta_min); P(theta_max); P(r_eps);
    P(r_theta); P(r_psi); P(d_theta); P(tau_m); P(h_int); P(eps0); P(theta0); P(psi0);
#undef P
    m->encoder_counts_eps = (int)v[VR_encoder_counts_eps];
    m->encoder_counts_theta = (int)v[VR_encoder_counts_theta];
    m->encoder_counts_psi = (int)v[VR_encoder_counts_psi];
    /* PlantParams.check */
    const struct { const char *name; double value; } positive[] = {
        {"g", m->g}, {"M_h", m->M_h}, {"L_a", m->L_a}, {"L_h", m->L_h}, {"J_eps", m->J_eps},
        {"J_theta", m->J_theta}, {"J_psi", m->J_psi}, {"V_max", m->V_max}, {"h_int", m->h_int}};
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++)
        if (!(positive[i].value > 0.0 && isfinite(positive[i].value)))
            FAIL("parameter %s = %s must be finite and > 0", positive[i].name, NUM(positive[i].value));
    const struct { const char *name; double value; } nonneg[] = {
        {"K_F", m->K_F}, {"K_F2", m->K_F2}, {"thrust_ratio_b", m->thrust_ratio_b}, {"M_w", m->M_w},
        {"L_w", m->L_w}, {"r_eps", m->r_eps}, {"r_theta", m->r_theta}, {"r_psi", m->r_psi},
        {"tau_m", m->tau_m}, {"encoder_counts_eps", m->encoder_counts_eps},
        {"encoder_counts_theta", m->encoder_counts_theta}, {"encoder_counts_psi", m->encoder_counts_psi}};
    for (size_t i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++)
        if (!(nonneg[i].value >= 0.0 && isfinite(nonneg[i].value)))
            FAIL("parameter %s = %s must be finite and >= 0", nonneg[i].name, NUM(nonneg[i].value));
    if (isnan(m->d_theta)) FAIL("parameter d_theta is NaN");
    if (!(m->eps_min < m->eps_max)) FAIL("parameter eps_min must be below eps_max");
    if (!(m->theta_min < m->theta_max)) FAIL("parameter theta_min must be below theta_max");
    if (!(m->eps_min <= m->eps0 && m->eps0 <= m->eps_max))
        FAIL("parameter eps0 = %s lies outside the elevation stops", NUM(m->eps0));
    if (!(m->theta_min <= m->theta0 && m->theta0 <= m->theta_max))
        FAIL("parameter theta0 = %s lies outside the pitch stops", NUM(m->theta0));
    m->mG = -(m->g * (m->M_h * m->L_a - m->M_w * m->L_w));
    m->pend = m->M_h * m->g * m->d_theta;
    /* HeliPlant.reset, then the facade's make_model: the inputs now, HeliPlant.initialize */
    double x0[8] = {m->eps0, 0.0, m->theta0, 0.0, m->psi0, 0.0, 0.0, 0.0};
    memcpy(m->x, x0, sizeof x0);
    m->Vf = v[VR_Vf], m->Vb = v[VR_Vb];
    m->F_eps = v[VR_F_eps], m->F_theta = v[VR_F_theta], m->F_psi = v[VR_F_psi];
    double *x = m->x;
    if (x[0] < m->eps_min) x[0] = m->eps_min, x[1] = 0.0 > x[1] ? 0.0 : x[1];
    else if (x[0] > m->eps_max) x[0] = m->eps_max, x[1] = 0.0 < x[1] ? 0.0 : x[1];
    if (x[2] < m->theta_min) x[2] = m->theta_min, x[3] = 0.0 > x[3] ? 0.0 : x[3];
    else if (x[2] > m->theta_max) x[2] = m->theta_max, x[3] = 0.0 < x[3] ? 0.0 : x[3];
    if (m->tau_m > 0.0) {
        x[6] = saturate(m->Vf, m->V_max);
        x[7] = saturate(m->Vb, m->V_max);
    }
    return 0;
}

static void publish(const ModelState *m, double *v) {
    const double *x = m->x;
    v[VR_eps] = x[0], v[VR_eps_dot] = x[1], v[VR_theta] = x[2];
    v[VR_theta_dot] = x[3], v[VR_psi] = x[4], v[VR_psi_dot] = x[5];
    v[VR_eps_meas] = quantize(x[0], m->encoder_counts_eps);
    v[VR_theta_meas] = quantize(x[2], m->encoder_counts_theta);
    v[VR_psi_meas] = quantize(x[4], m->encoder_counts_psi);
}

void model_publish_initial(void *state, double *v) { publish((const ModelState *)state, v); }

/* The 8 derivatives for the held inputs (HeliPlant._derivative_function): state
 * (e, de, th, dth, dps, vf, vb) and the saturated commands Vf_cmd, Vb_cmd [V]. */
static void derivatives(const ModelState *m, double Vf_cmd, double Vb_cmd, double e, double de, double th,
                        double dth, double dps, double vf, double vb, double d[8]) {
    double Vf, Vb, dvf, dvb, Ff, Fb;
    if (m->tau_m > 0.0) {
        Vf = vf, Vb = vb;
        dvf = (Vf_cmd - vf) / m->tau_m;
        dvb = (Vb_cmd - vb) / m->tau_m;
    } else {
        Vf = Vf_cmd, Vb = Vb_cmd, dvf = 0.0, dvb = 0.0;
    }
    if (m->K_F2 > 0.0) {
        Ff = m->K_F2 * Vf * fabs(Vf);
        Fb = m->thrust_ratio_b * (m->K_F2 * Vb * fabs(Vb));
    } else {
        Ff = m->K_F * Vf;
        Fb = m->thrust_ratio_b * (m->K_F * Vb);
    }
    double u1 = Ff + Fb; /* (5) */
    double u2 = Ff - Fb; /* (5) */
    double ce = cos(e), st = sin(th);
    double dd_e = (m->mG * ce + m->L_a * cos(th) * u1 + m->F_eps - m->r_eps * de) / m->J_eps; /* (2) */
    double dd_th = (m->L_h * u2 + m->F_theta - m->r_theta * dth - m->pend * ce * st) / m->J_theta; /* (3) */
    double dd_psi = (m->L_a * ce * st * u1 + m->F_psi - m->r_psi * dps) / m->J_psi; /* (4) */
    /* hard stops: resting on a stop while pushed into it, the arm does not move */
    if (e <= m->eps_min && de <= 0.0 && dd_e < 0.0) de = 0.0, dd_e = 0.0;
    else if (e >= m->eps_max && de >= 0.0 && dd_e > 0.0) de = 0.0, dd_e = 0.0;
    if (th <= m->theta_min && dth <= 0.0 && dd_th < 0.0) dth = 0.0, dd_th = 0.0;
    else if (th >= m->theta_max && dth >= 0.0 && dd_th > 0.0) dth = 0.0, dd_th = 0.0;
    d[0] = de, d[1] = dd_e, d[2] = dth, d[3] = dd_th, d[4] = dps, d[5] = dd_psi, d[6] = dvf, d[7] = dvb;
}

int model_step(void *state, double *v, double t, double h, char *msg) {
    ModelState *m = (ModelState *)state;
    (void)t;
    m->Vf = v[VR_Vf], m->Vb = v[VR_Vb];
    m->F_eps = v[VR_F_eps], m->F_theta = v[VR_F_theta], m->F_psi = v[VR_F_psi];
    if (!(h > 0.0)) FAIL("step size %s must be > 0", NUM(h));
    /* HeliPlant.advance: at most MAX_SUBSTEPS substeps (plant.py) */
    if (!(h / m->h_int - 1e-9 <= MAX_SUBSTEPS))
        FAIL("step size %s s needs more than %d RK4 substeps of at most h_int = %s s: take shorter "
             "communication steps", NUM(h), MAX_SUBSTEPS, NUM(m->h_int));
    /* HeliPlant.advance: n = max(1, ceil(h / h_int - 1e-9)) RK4 substeps of h / n */
    double nn = ceil(h / m->h_int - 1e-9);
    long n = nn < 1.0 ? 1 : (long)nn;
    double dt = h / (double)n, hdt = 0.5 * dt, dt6 = dt / 6.0;
    double Vf_cmd = saturate(m->Vf, m->V_max), Vb_cmd = saturate(m->Vb, m->V_max);
    double *x = m->x;
    double e = x[0], de = x[1], th = x[2], dth = x[3], ps = x[4], dps = x[5], vf = x[6], vb = x[7];
    double a[8], b[8], c[8], d[8];
    for (long i = 0; i < n; i++) {
        derivatives(m, Vf_cmd, Vb_cmd, e, de, th, dth, dps, vf, vb, a);
        derivatives(m, Vf_cmd, Vb_cmd, e + hdt * a[0], de + hdt * a[1], th + hdt * a[2], dth + hdt * a[3],
                    dps + hdt * a[5], vf + hdt * a[6], vb + hdt * a[7], b);
        derivatives(m, Vf_cmd, Vb_cmd, e + hdt * b[0], de + hdt * b[1], th + hdt * b[2], dth + hdt * b[3],
                    dps + hdt * b[5], vf + hdt * b[6], vb + hdt * b[7], c);
        derivatives(m, Vf_cmd, Vb_cmd, e + dt * c[0], de + dt * c[1], th + dt * c[2], dth + dt * c[3],
                    dps + dt * c[5], vf + dt * c[6], vb + dt * c[7], d);
        e = e + dt6 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0]);
        de = de + dt6 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1]);
        th = th + dt6 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2]);
        dth = dth + dt6 * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3]);
        ps = ps + dt6 * (a[4] + 2.0 * b[4] + 2.0 * c[4] + d[4]);
        dps = dps + dt6 * (a[5] + 2.0 * b[5] + 2.0 * c[5] + d[5]);
        vf = vf + dt6 * (a[6] + 2.0 * b[6] + 2.0 * c[6] + d[6]);
        vb = vb + dt6 * (a[7] + 2.0 * b[7] + 2.0 * c[7] + d[7]);
        /* the stops: positions clamped, the velocity into a stop set to zero */
        if (e < m->eps_min) e = m->eps_min, de = 0.0 > de ? 0.0 : de;
        else if (e > m->eps_max) e = m->eps_max, de = 0.0 < de ? 0.0 : de;
        if (th < m->theta_min) th = m->theta_min, dth = 0.0 > dth ? 0.0 : dth;
        else if (th > m->theta_max) th = m->theta_max, dth = 0.0 < dth ? 0.0 : dth;
    }
    x[0] = e, x[1] = de, x[2] = th, x[3] = dth, x[4] = ps, x[5] = dps, x[6] = vf, x[7] = vb;
    publish(m, v);
    return 0;
}
