// Pinocchio anchor harness (run.sh, step 4): Pinocchio's rnea, crba and aba against the
// generated inverse_dynamics, mass_matrix and forward_dynamics of one arm, interleaved in one
// process over the same random states.
//
//   harness ARM MODEL.txt GX GY GZ STATES ROUNDS REPS LO1 HI1 ... LON HIN
//
// By default Pinocchio is used header-only: PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION is not
// defined, so rnea/crba/aba are instantiated here, with the same -O3 -march=native as the
// harness (the wheel's precompiled instantiations are generic x86-64; run.sh's PIN_WHEEL=1
// defines it and links libpinocchio_default to time those instead). The model is the one Pinocchio's
// Python bindings parsed from the URDF (check.py saves it with Model.saveToText; loadFromText
// reads it back, through the wheel's libboost_serialization). The generated side is the ffi
// staticlib (no cross-language inlining: both sides are plain calls).
//
// Each round times every function over all states (REPS sweeps, the per-call mean of the sweeps),
// the functions in a rotated order each round; it prints min and median ns per call over the
// rounds and the ratios generated / pinocchio of the mins, of the medians, and the median of the
// per-round ratios. Before timing it checks that the two sides agree at every state.
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <random>
#include <string>
#include <vector>

extern "C" {
#define ARM(a)                                                                          \
    size_t a##_n();                                                                     \
    int a##_inverse_dynamics(const double*, const double*, const double*, double*);     \
    void a##_mass_matrix(const double*, double*);                                       \
    int a##_forward_dynamics(const double*, const double*, const double*, double*);
ARM(ur5)
ARM(spatial_arm)
ARM(serial_chain_7)
#undef ARM
}

struct Ours {
    size_t (*n)();
    int (*id)(const double*, const double*, const double*, double*);
    void (*mm)(const double*, double*);
    int (*fd)(const double*, const double*, const double*, double*);
};

static Ours ours_of(const std::string& arm) {
#define ARM(a) \
    if (arm == #a) return Ours{a##_n, a##_inverse_dynamics, a##_mass_matrix, a##_forward_dynamics};
    ARM(ur5)
    ARM(spatial_arm)
    ARM(serial_chain_7)
#undef ARM
    std::fprintf(stderr, "unknown arm %s\n", arm.c_str());
    std::exit(2);
}

static volatile double sink;

static double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    size_t k = v.size();
    return k % 2 ? v[k / 2] : 0.5 * (v[k / 2 - 1] + v[k / 2]);
}

static double rel(double a, double b) { return std::fabs(a - b) / std::max(1.0, std::fabs(b)); }

int main(int argc, char** argv) {
    if (argc < 9) {
        std::fprintf(stderr, "usage: %s ARM MODEL.txt GX GY GZ STATES ROUNDS REPS LO HI ...\n", argv[0]);
        return 2;
    }
    const std::string arm = argv[1];
    const Ours ours = ours_of(arm);
    pinocchio::Model model;
    model.loadFromText(argv[2]);
    model.gravity.linear() << std::atof(argv[3]), std::atof(argv[4]), std::atof(argv[5]);
    pinocchio::Data data(model);
    const int states = std::atoi(argv[6]), rounds = std::atoi(argv[7]), reps = std::atoi(argv[8]);
    const int n = (int)ours.n();
    if (model.nq != n || model.nv != n || argc != 9 + 2 * n) {
        std::fprintf(stderr, "%s: nq %d nv %d, generated N %d, %d limits given\n", arm.c_str(),
                     (int)model.nq, (int)model.nv, n, (argc - 9) / 2);
        return 2;
    }
    std::vector<double> lo(n), hi(n);
    for (int i = 0; i < n; ++i) {
        lo[i] = std::atof(argv[9 + 2 * i]);
        hi[i] = std::atof(argv[10 + 2 * i]);
    }

    // States: q in the joint limits, v in [-2, 2] rad/s, a in [-5, 5] rad/s², tau in
    // [-20, 20] N m (forward dynamics), the same numbers for both sides.
    std::mt19937_64 rng(20240917);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<Eigen::VectorXd> Q, V, A, T;
    std::vector<double> q(states * n), v(states * n), a(states * n), t(states * n);
    for (int s = 0; s < states; ++s) {
        Eigen::VectorXd qs(n), vs(n), as(n), ts(n);
        for (int i = 0; i < n; ++i) {
            qs[i] = lo[i] + (hi[i] - lo[i]) * u(rng);
            vs[i] = -2.0 + 4.0 * u(rng);
            as[i] = -5.0 + 10.0 * u(rng);
            ts[i] = -20.0 + 40.0 * u(rng);
            q[s * n + i] = qs[i];
            v[s * n + i] = vs[i];
            a[s * n + i] = as[i];
            t[s * n + i] = ts[i];
        }
        Q.push_back(qs);
        V.push_back(vs);
        A.push_back(as);
        T.push_back(ts);
    }

    // Agreement at every state.
    double e_id = 0, e_mm = 0, e_fd = 0;
    std::vector<double> out(n), m(n * n);
    for (int s = 0; s < states; ++s) {
        pinocchio::rnea(model, data, Q[s], V[s], A[s]);
        if (ours.id(&q[s * n], &v[s * n], &a[s * n], out.data())) return 3;
        for (int i = 0; i < n; ++i) e_id = std::max(e_id, rel(out[i], data.tau[i]));
        pinocchio::crba(model, data, Q[s]);
        ours.mm(&q[s * n], m.data());
        for (int i = 0; i < n; ++i)
            for (int j = i; j < n; ++j) {
                e_mm = std::max(e_mm, rel(m[i * n + j], data.M(i, j)));
                e_mm = std::max(e_mm, rel(m[j * n + i], data.M(i, j)));
            }
        pinocchio::aba(model, data, Q[s], V[s], T[s]);
        if (ours.fd(&q[s * n], &v[s * n], &t[s * n], out.data())) return 3;
        for (int i = 0; i < n; ++i) e_fd = std::max(e_fd, rel(out[i], data.ddq[i]));
    }
    const double bound = 1e-9;
    const bool agree = e_id <= bound && e_mm <= bound && e_fd <= bound;

    // One sweep: `reps` passes over every state, one call each, a checksum into `sink`; the
    // call is inlined into the loop (a template per case), so neither side pays an indirection.
    auto sweep = [&](auto&& call) {
        double acc = 0;
        auto t0 = std::chrono::steady_clock::now();
        for (int r = 0; r < reps; ++r)
            for (int s = 0; s < states; ++s) acc += call(s);
        auto t1 = std::chrono::steady_clock::now();
        sink = sink + acc;
        return std::chrono::duration<double, std::nano>(t1 - t0).count() / (double(reps) * states);
    };
    struct Case {
        const char* name;
        std::function<double()> run;  // one sweep, ns per call
        std::vector<double> ns;
    };
    std::vector<Case> cases = {
        {"pin_rnea", [&] {
             return sweep([&](int s) { return pinocchio::rnea(model, data, Q[s], V[s], A[s])[n - 1]; });
         }, {}},
        {"gen_inverse_dynamics", [&] {
             return sweep([&](int s) {
                 ours.id(&q[s * n], &v[s * n], &a[s * n], out.data());
                 return out[n - 1];
             });
         }, {}},
        {"pin_crba", [&] {
             return sweep([&](int s) { return pinocchio::crba(model, data, Q[s])(0, n - 1); });
         }, {}},
        {"pin_crba_world", [&] {
             return sweep([&](int s) {
                 return pinocchio::crba(model, data, Q[s], pinocchio::Convention::WORLD)(0, n - 1);
             });
         }, {}},
        {"gen_mass_matrix", [&] {
             return sweep([&](int s) {
                 ours.mm(&q[s * n], m.data());
                 return m[n - 1];
             });
         }, {}},
        {"pin_aba", [&] {
             return sweep([&](int s) { return pinocchio::aba(model, data, Q[s], V[s], T[s])[n - 1]; });
         }, {}},
        {"pin_aba_world", [&] {
             return sweep([&](int s) {
                 return pinocchio::aba(model, data, Q[s], V[s], T[s], pinocchio::Convention::WORLD)[n - 1];
             });
         }, {}},
        {"gen_forward_dynamics", [&] {
             return sweep([&](int s) {
                 ours.fd(&q[s * n], &v[s * n], &t[s * n], out.data());
                 return out[n - 1];
             });
         }, {}},
    };
    for (auto& c : cases) c.run();  // warm-up
    const int k = (int)cases.size();
    for (int r = 0; r < rounds; ++r)
        for (int i = 0; i < k; ++i) {
            Case& c = cases[(i + r) % k];
            c.ns.push_back(c.run());
        }

    auto find = [&](const char* name) -> Case& {
        for (auto& c : cases)
            if (!std::strcmp(c.name, name)) return c;
        std::abort();
    };
    std::printf("%s: N %d, %d states, %d rounds x %d sweeps; agreement (max rel, bound %g): "
                "rnea %.2e, crba %.2e, aba %.2e: %s\n",
                arm.c_str(), n, states, rounds, reps, bound, e_id, e_mm, e_fd,
                agree ? "ok" : "FAILED");
    for (auto& c : cases)
        std::printf("  %-22s min %9.1f ns   median %9.1f ns\n", c.name,
                    *std::min_element(c.ns.begin(), c.ns.end()), median(c.ns));
    auto ratio = [&](const char* what, const char* gen, std::vector<const char*> pins) {
        Case& g = find(gen);
        // Against Pinocchio's faster convention (by median) of the ones timed.
        const char* best = pins[0];
        for (auto p : pins)
            if (median(find(p).ns) < median(find(best).ns)) best = p;
        Case& p = find(best);
        std::vector<double> paired;
        for (int r = 0; r < rounds; ++r) paired.push_back(g.ns[r] / p.ns[r]);
        double rmin = *std::min_element(g.ns.begin(), g.ns.end()) /
                      *std::min_element(p.ns.begin(), p.ns.end());
        double rmed = median(g.ns) / median(p.ns);
        std::printf("  ratio %-28s %-15s min %.3f   median %.3f   paired median %.3f\n", what,
                    best, rmin, rmed, median(paired));
        std::printf("RESULT arm=%s what=%s gen_min=%.1f gen_med=%.1f pin=%s pin_min=%.1f "
                    "pin_med=%.1f ratio_min=%.3f ratio_med=%.3f ratio_paired=%.3f\n",
                    arm.c_str(), what, *std::min_element(g.ns.begin(), g.ns.end()), median(g.ns),
                    best, *std::min_element(p.ns.begin(), p.ns.end()), median(p.ns), rmin, rmed,
                    median(paired));
    };
    ratio("inverse_dynamics/rnea", "gen_inverse_dynamics", {"pin_rnea"});
    ratio("mass_matrix/crba", "gen_mass_matrix", {"pin_crba", "pin_crba_world"});
    ratio("forward_dynamics/aba", "gen_forward_dynamics", {"pin_aba", "pin_aba_world"});
    return agree ? 0 : 1;
}
