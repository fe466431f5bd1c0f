/* knee_5bar inverse dynamics: generated (Rust, through the ffi staticlib) beside SymPy's cse C.
 *
 * 1. States: random actuated angles uniform within the spec's Q1/Q2 limits (sympy_knee.h),
 *    passive angles from generated::knee_5bar::passive_coordinates (failures skipped),
 *    random qd_a in [-3, 3] rad/s and qdd_a in [-20, 20] rad/s^2; fixed seed.
 * 2. Agreement: per state |tau_ours - tau_sympy|_inf / |tau_ours|_inf, max over the states,
 *    must be <= 1e-9 (exit 1 otherwise).
 *    The same for inverse_dynamics_at against inverse_dynamics, with each state's sin/cos from
 *    Kinematics::new (ours_kinematics_new, computed once when the states are made and stored
 *    with them): bit-identical count and max relative difference, which must be <= 1e-15
 *    (exit 1 otherwise). Also reported, not checked: the same fed glibc sincos instead.
 * 3. Timing: ROUNDS interleaved rounds (after one warm-up round); in each, three columns over
 *    all states REPS times: ours (inverse_dynamics), ours_at (inverse_dynamics_at given the
 *    stored sin/cos, i.e. what a controller pays per call once the cycle's Kinematics exists)
 *    and sympy's; the order rotates each round. Every tau goes into a volatile sink. Per-call ns
 *    of each round -> min and median.
 * 4. Trig floor, in the same rounds: the sines and cosines alone, per state, as each side needs
 *    them: glibc sincos of q1, q2, q1+q3, q2+q4 (what gcc makes of sympy's 4 sin + 4 cos) and
 *    Rust libm sin and cos of q1..q4 (ours_trig_floor), and Kinematics::new alone
 *    (ours_kinematics_new: one kernel sincos over 4 angles and a finite check; the split of inverse_dynamics into
 *    Kinematics::new + inverse_dynamics_at).
 *
 * Usage: ./harness [rounds [reps [states]]]   (defaults 25, 4, 1000)
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sympy_knee.h"

int32_t ours_inverse_dynamics(const double *q, const double *qd_a, const double *qdd_a,
                              double *tau);
int32_t ours_inverse_dynamics_at(const double *q, const double *sin, const double *cos,
                                 const double *qd_a, const double *qdd_a, double *tau);
int32_t ours_kinematics_new(const double *q, double *sin, double *cos);
int32_t ours_passive_coordinates(const double *qa, double *q);
double ours_trig_floor(const double *q);

static volatile double sink;

static uint64_t rng_state = 0x5eed5eed1234abcdULL;
static double uniform(double lo, double hi) {
    /* splitmix64 */
    uint64_t z = (rng_state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return lo + (hi - lo) * ((double)(z >> 11) * (1.0 / 9007199254740992.0));
}

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n) {
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static double minimum(const double *v, int n) {
    double m = v[0];
    for (int i = 1; i < n; i++) m = v[i] < m ? v[i] : m;
    return m;
}

typedef struct {
    double q[4], qd[2], qdd[2];
    double sn[4], cs[4]; /* sin, cos of q from Kinematics::new, computed once per state */
} State;

static double time_ours(const State *s, int n, int reps) {
    double tau[2];
    double t0 = now_ns();
    for (int r = 0; r < reps; r++)
        for (int i = 0; i < n; i++) {
            ours_inverse_dynamics(s[i].q, s[i].qd, s[i].qdd, tau);
            sink += tau[0] + tau[1];
        }
    return (now_ns() - t0) / ((double)n * reps);
}

static double time_ours_at(const State *s, int n, int reps) {
    double tau[2];
    double t0 = now_ns();
    for (int r = 0; r < reps; r++)
        for (int i = 0; i < n; i++) {
            ours_inverse_dynamics_at(s[i].q, s[i].sn, s[i].cs, s[i].qd, s[i].qdd, tau);
            sink += tau[0] + tau[1];
        }
    return (now_ns() - t0) / ((double)n * reps);
}

static double time_kin_new(const State *s, int n, int reps) {
    double sn[4], cs[4];
    double t0 = now_ns();
    for (int r = 0; r < reps; r++)
        for (int i = 0; i < n; i++) {
            ours_kinematics_new(s[i].q, sn, cs);
            sink += sn[0] + cs[1] + sn[2] + cs[3];
        }
    return (now_ns() - t0) / ((double)n * reps);
}

static double time_sympy(const State *s, int n, int reps) {
    double tau[2];
    double t0 = now_ns();
    for (int r = 0; r < reps; r++)
        for (int i = 0; i < n; i++) {
            sympy_inverse_dynamics(s[i].q, s[i].qd, s[i].qdd, tau);
            sink += tau[0] + tau[1];
        }
    return (now_ns() - t0) / ((double)n * reps);
}

__attribute__((noinline)) static double c_trig_floor(const double *q) {
    double s[4], c[4];
    sincos(q[0], &s[0], &c[0]);
    sincos(q[1], &s[1], &c[1]);
    sincos(q[0] + q[2], &s[2], &c[2]);
    sincos(q[1] + q[3], &s[3], &c[3]);
    return s[0] + c[0] + s[1] + c[1] + s[2] + c[2] + s[3] + c[3];
}

static double time_trig(double (*f)(const double *), const State *s, int n, int reps) {
    double t0 = now_ns();
    for (int r = 0; r < reps; r++)
        for (int i = 0; i < n; i++) sink += f(s[i].q);
    return (now_ns() - t0) / ((double)n * reps);
}

int main(int argc, char **argv) {
    int rounds = argc > 1 ? atoi(argv[1]) : 25;
    int reps = argc > 2 ? atoi(argv[2]) : 4;
    int n = argc > 3 ? atoi(argv[3]) : 1000;
    if (rounds < 1 || reps < 1 || n < 1) return 2;
    State *s = malloc(sizeof(State) * (size_t)n);
    int got = 0, tries = 0, skipped = 0;
    while (got < n) {
        if (++tries > 100 * n) {
            fprintf(stderr, "too many failed states (%d of %d)\n", skipped, tries);
            return 2;
        }
        double qa[2] = {uniform(QA0_MIN, QA0_MAX), uniform(QA1_MIN, QA1_MAX)};
        State st;
        if (ours_passive_coordinates(qa, st.q) != 0) {
            skipped++;
            continue;
        }
        st.qd[0] = uniform(-3, 3);
        st.qd[1] = uniform(-3, 3);
        st.qdd[0] = uniform(-20, 20);
        st.qdd[1] = uniform(-20, 20);
        double tau[2];
        if (ours_inverse_dynamics(st.q, st.qd, st.qdd, tau) != 0) {
            skipped++;
            continue;
        }
        if (ours_kinematics_new(st.q, st.sn, st.cs) != 0) {
            fprintf(stderr, "Kinematics::new failed at a state inverse_dynamics accepted\n");
            return 2;
        }
        s[got++] = st;
    }

    /* Agreement. */
    double worst = 0, worst_abs = 0, tau_max = 0;
    int worst_i = -1;
    for (int i = 0; i < n; i++) {
        double a[2], b[2];
        ours_inverse_dynamics(s[i].q, s[i].qd, s[i].qdd, a);
        sympy_inverse_dynamics(s[i].q, s[i].qd, s[i].qdd, b);
        double d = fmax(fabs(a[0] - b[0]), fabs(a[1] - b[1]));
        double m = fmax(fabs(a[0]), fabs(a[1]));
        double rel = d / (m > 0 ? m : 1e-300);
        if (!(rel <= worst)) { /* NaN counts as worst */
            worst = rel;
            worst_i = i;
        }
        worst_abs = fmax(worst_abs, d);
        tau_max = fmax(tau_max, m);
    }
    static const double q_min[4] = Q_MIN_INIT, q_max[4] = Q_MAX_INIT;
    int outside = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < 4; j++)
            if (s[i].q[j] < q_min[j] || s[i].q[j] > q_max[j]) {
                outside++;
                break;
            }
    printf("states: %d (%d candidate poses skipped: no assembly or singular; %d kept with a passive "
           "angle outside its spec limits)\n",
           n, skipped, outside);
    printf("agreement: max |dtau|_inf/|tau|_inf = %.3g (state %d), max |dtau| = %.3g N m, "
           "max |tau| = %.3g N m\n",
           worst, worst_i, worst_abs, tau_max);
    if (!(worst <= 1e-9)) {
        const State *w = &s[worst_i];
        fprintf(stderr, "DISAGREE at q = (%.17g, %.17g, %.17g, %.17g), qd_a = (%.17g, %.17g), "
                        "qdd_a = (%.17g, %.17g)\n",
                w->q[0], w->q[1], w->q[2], w->q[3], w->qd[0], w->qd[1], w->qdd[0], w->qdd[1]);
        return 1;
    }

    /* inverse_dynamics_at (given Kinematics::new's sin/cos) against inverse_dynamics. */
    double at_worst = 0, at_glibc_worst = 0;
    int at_worst_i = -1, at_exact = 0;
    for (int i = 0; i < n; i++) {
        double a[2], b[2], g[2], gs[4], gc[4];
        ours_inverse_dynamics(s[i].q, s[i].qd, s[i].qdd, a);
        int rb = ours_inverse_dynamics_at(s[i].q, s[i].sn, s[i].cs, s[i].qd, s[i].qdd, b);
        for (int j = 0; j < 4; j++) sincos(s[i].q[j], &gs[j], &gc[j]);
        ours_inverse_dynamics_at(s[i].q, gs, gc, s[i].qd, s[i].qdd, g);
        double m = fmax(fabs(a[0]), fabs(a[1]));
        m = m > 0 ? m : 1e-300;
        double rel = fmax(fabs(a[0] - b[0]), fabs(a[1] - b[1])) / m;
        double rel_g = fmax(fabs(a[0] - g[0]), fabs(a[1] - g[1])) / m;
        if (rb == 0 && memcmp(a, b, sizeof a) == 0) at_exact++;
        if (!(rel <= at_worst)) {
            at_worst = rel;
            at_worst_i = i;
        }
        if (!(rel_g <= at_glibc_worst)) at_glibc_worst = rel_g;
    }
    char at_where[32] = "";
    if (at_worst_i >= 0) snprintf(at_where, sizeof at_where, " (state %d)", at_worst_i);
    printf("inverse_dynamics_at (sin/cos from Kinematics::new) vs inverse_dynamics: bit-identical "
           "at %d of %d states, max |dtau|_inf/|tau|_inf = %.3g%s; fed glibc sincos instead: "
           "%.3g\n",
           at_exact, n, at_worst, at_where, at_glibc_worst);
    if (!(at_worst <= 1e-15)) {
        fprintf(stderr, "inverse_dynamics_at DISAGREES with inverse_dynamics beyond 1e-15\n");
        return 1;
    }

    /* Timing. */
    time_ours(s, n, reps);
    time_ours_at(s, n, reps);
    time_sympy(s, n, reps);
    time_kin_new(s, n, reps);
    double *to = malloc(sizeof(double) * (size_t)rounds);
    double *ta = malloc(sizeof(double) * (size_t)rounds);
    double *tk = malloc(sizeof(double) * (size_t)rounds);
    double *pair_at = malloc(sizeof(double) * (size_t)rounds);
    double *ts = malloc(sizeof(double) * (size_t)rounds);
    double *tc = malloc(sizeof(double) * (size_t)rounds);
    double *tr = malloc(sizeof(double) * (size_t)rounds);
    double *pair = malloc(sizeof(double) * (size_t)rounds);
    for (int r = 0; r < rounds; r++) {
        /* Rotate the order: (ours, at, sympy), (at, sympy, ours), (sympy, ours, at), ... */
        for (int k = 0; k < 3; k++) switch ((r + k) % 3) {
            case 0: to[r] = time_ours(s, n, reps); break;
            case 1: ta[r] = time_ours_at(s, n, reps); break;
            default: ts[r] = time_sympy(s, n, reps); break;
            }
        pair[r] = to[r] / ts[r];
        pair_at[r] = ta[r] / ts[r];
        tc[r] = time_trig(c_trig_floor, s, n, reps);
        tr[r] = time_trig(ours_trig_floor, s, n, reps);
        tk[r] = time_kin_new(s, n, reps);
    }
    double pair_med = median(pair, rounds), pair_at_med = median(pair_at, rounds);
    double a_min = minimum(ta, rounds), a_med = median(ta, rounds);
    double k_min = minimum(tk, rounds), k_med = median(tk, rounds);
    double tc_min = minimum(tc, rounds), tr_min = minimum(tr, rounds);
    double o_min = minimum(to, rounds), s_min = minimum(ts, rounds);
    double o_med = median(to, rounds), s_med = median(ts, rounds);
    printf("rounds: %d, each %d x %d states per column (interleaved: ours, ours_at, sympy; the "
           "order rotates each round)\n",
           rounds, reps, n);
    printf("RESULT states=%d rounds=%d reps=%d ours_min=%.1f ours_med=%.1f sympy_min=%.1f "
           "sympy_med=%.1f ratio_min=%.2f ratio_med=%.2f ratio_paired_med=%.2f trig_glibc_min=%.1f "
           "trig_libm_min=%.1f agree=%.3g at_min=%.1f at_med=%.1f ratio_at_min=%.2f ratio_at_med=%.2f "
           "ratio_at_paired_med=%.2f kin_new_min=%.1f kin_new_med=%.1f at_bitexact=%d "
           "at_agree=%.3g at_agree_glibc=%.3g\n",
           n, rounds, reps, o_min, o_med, s_min, s_med, o_min / s_min, o_med / s_med, pair_med,
           tc_min, tr_min, worst, a_min, a_med, a_min / s_min, a_med / s_med, pair_at_med, k_min,
           k_med, at_exact, at_worst, at_glibc_worst);
    free(pair);
    free(pair_at);
    free(ta);
    free(tk);
    free(tc);
    free(tr);
    free(to);
    free(ts);
    free(s);
    return 0;
}
