/*
 * bench_qpoases.cpp - qpOASES::QProblemB (box constraints only) timed from
 * C++ on the instances of benchmarks/bench.py, the way an MPC loop uses it: one
 * object, init() on the first instance (set-up, untimed), then per step
 * hotstart(g, lb, ub, nWSR) + getPrimalSolution.  The timed region is exactly
 * that (g and the bounds are computed beforehand, as for the Python peers).
 *
 *   bench_qpoases DATA_FILE [ROUNDS] [CONFIG ...]
 *
 * CONFIG = OPTIONS[:HESSIAN]: OPTIONS one of default, mpc, reliable
 * (Options::setToDefault / setToMPC / setToReliable, then printLevel =
 * PL_NONE), HESSIAN one of posdef (HST_POSDEF, the default: Hr is positive
 * definite) or unknown (HST_UNKNOWN, qpOASES checks it).  Default configs:
 * "mpc" and "default".  One JSON line per config on stdout, times in ns,
 * max_err in V; iterations = sum of the nWSR hotstart returns over one pass.
 */
#include "peers_common.h"

#include <qpOASES.hpp>

#include <string>
#include <vector>

USING_NAMESPACE_QPOASES

static const char *DEFAULT_CONFIGS[] = {"mpc", "default"};
static const int_t NWSR_MAX = 1000; /* per hotstart; never reached here (see not_solved) */

static const char *yn(BooleanType b) { return b == BT_TRUE ? "1" : "0"; }

static int run(const peers_data *d, int rounds, const std::string &config)
{
    std::string opt = config.substr(0, config.find(':'));
    std::string hess = config.find(':') == std::string::npos ? "posdef"
                                                             : config.substr(config.find(':') + 1);
    Options o;
    if (opt == "default") o.setToDefault();
    else if (opt == "mpc") o.setToMPC();
    else if (opt == "reliable") o.setToReliable();
    else {
        fprintf(stderr, "bench_qpoases: bad config '%s' (default|mpc|reliable[:posdef|unknown])\n",
                config.c_str());
        return 2;
    }
    if (hess != "posdef" && hess != "unknown") {
        fprintf(stderr, "bench_qpoases: bad Hessian type '%s'\n", hess.c_str());
        return 2;
    }
    o.printLevel = PL_NONE;
    const int nb = d->nb;
    const long N = d->N;
    QProblemB qp(nb, hess == "posdef" ? HST_POSDEF : HST_UNKNOWN);
    qp.setOptions(o);
    std::vector<double> z(nb), t((size_t)N * (size_t)rounds);
    int_t nwsr = NWSR_MAX;
    long iters = 0, fails = 0, reinit = 0;
    double maxerr = 0.0;
    /* set-up: init on the first instance (H is shallow-copied: d->Hr stays alive) */
    if (qp.init(d->Hr, d->g, d->lb, d->ub, nwsr) != SUCCESSFUL_RETURN) {
        fprintf(stderr, "bench_qpoases: init failed\n");
        return 3;
    }
    const double overhead = peers_timer_overhead();
    for (int r = 0; r < rounds; ++r)
        for (long k = 0; k < N; ++k) {
            const double *g = d->g + k * nb, *lb = d->lb + k * nb, *ub = d->ub + k * nb;
            double a = peers_now_ns();
            nwsr = NWSR_MAX;
            returnValue rv = qp.hotstart(g, lb, ub, nwsr);
            qp.getPrimalSolution(z.data());
            double b = peers_now_ns();
            t[(size_t)r * (size_t)N + (size_t)k] = b - a - overhead;
            if (rv != SUCCESSFUL_RETURN) { /* what a loop would do: re-init (untimed) */
                int_t n2 = NWSR_MAX;
                ++reinit;
                qp.init(d->Hr, g, lb, ub, n2);
                qp.getPrimalSolution(z.data());
            }
            double e = peers_err(d, k, z.data()); /* every round: warm starts differ per round */
            if (!(e <= maxerr)) maxerr = e;
            if (r == 0) {
                iters += (long)nwsr;
                fails += rv != SUCCESSFUL_RETURN;
            }
        }
    double pass_ns;
    { /* whole passes without the per-call clock reads */
        double p0 = peers_now_ns();
        for (int r = 0; r < rounds; ++r)
            for (long k = 0; k < N; ++k) {
                nwsr = NWSR_MAX;
                qp.hotstart(d->g + k * nb, d->lb + k * nb, d->ub + k * nb, nwsr);
                qp.getPrimalSolution(z.data());
            }
        pass_ns = (peers_now_ns() - p0) / ((double)rounds * (double)N);
    }
    char solver[96], settings[640];
    snprintf(solver, sizeof(solver), "qpoases (hotstart, %s options%s, C++)", opt.c_str(),
             hess == "posdef" ? "" : ", Hessian type unknown");
    snprintf(settings, sizeof(settings),
             "QProblemB(nV=%d, %s), Options::setTo%s + printLevel PL_NONE: "
             "terminationTolerance %.2e, boundTolerance %.2e, enableRegularisation %s "
             "(epsRegularisation %.2e, numRegularisationSteps %d), enableFarBounds %s, "
             "enableFlippingBounds %s, enableRamping %s, enableNZCTests %s, "
             "enableDriftCorrection %d, enableCholeskyRefactorisation %d, "
             "numRefinementSteps %d; init on instance 0 untimed, then hotstart(g, lb, ub, "
             "nWSR<=%d) + getPrimalSolution per step; %ld failed hotstarts re-initialised",
             nb, hess == "posdef" ? "HST_POSDEF" : "HST_UNKNOWN",
             opt == "mpc" ? "MPC" : opt == "default" ? "Default" : "Reliable",
             o.terminationTolerance, o.boundTolerance, yn(o.enableRegularisation),
             o.epsRegularisation, (int)o.numRegularisationSteps, yn(o.enableFarBounds),
             yn(o.enableFlippingBounds), yn(o.enableRamping), yn(o.enableNZCTests),
             (int)o.enableDriftCorrection, (int)o.enableCholeskyRefactorisation,
             (int)o.numRefinementSteps, (int)NWSR_MAX, reinit);
    peers_print(solver, t.data(), (long)rounds * N, pass_ns, maxerr, iters, fails, N, settings);
    return 0;
}

int main(int argc, char **argv)
{
    peers_data d;
    if (argc < 2) {
        fprintf(stderr, "usage: %s DATA_FILE [ROUNDS] [OPTIONS[:HESSIAN] ...]\n", argv[0]);
        return 2;
    }
    int rounds = argc > 2 ? atoi(argv[2]) : 5;
    if (rounds < 1) rounds = 1;
    int rc = peers_load(argv[1], &d);
    if (rc) return rc;
    if (argc > 3) {
        for (int c = 3; c < argc; ++c)
            if ((rc = run(&d, rounds, argv[c]))) return rc;
    } else {
        for (const char *c : DEFAULT_CONFIGS)
            if ((rc = run(&d, rounds, c))) return rc;
    }
    return 0;
}
