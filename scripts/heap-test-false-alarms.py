#!/usr/bin/env python3
"""False-alarm rate of the diagnosis's heap test under its own model (docs/cli.md, "Why the
controls fail the heap test more often than its 1e-3").

Two conditions, each judged by n_photos photos against n_fillings DEM fillings of 4 views. A
photo or a view is one side view of one filling: angle = between-filling part (variance B) +
that view's own part (variance W). Nothing is hidden, so every rejection is a false alarm. The
noise is computed as calib::CheckHeaps does: heap_var pools the views' variance with the photos'
about their mean, sigma^2 = heap_var + se^2 (se: the DEM mean's, from its fillings' means), and
the group's chi2 on 6 dof is compared with its 1e-3 and 1e-2 points. The views' variance weighs
by n_views - 1 dof (as calib::CheckHeaps does) or by n_fillings - 1 (tried). A photo's own
regression u is taken equal to the views' (its extra term 0): the operator's share is inside W.
Pure Python, fixed seed.

usage: heap-test-false-alarms.py [TRIALS]   (default 100000; about 1.5 min per row at 10^5)
"""
import math
import random
import sys

CHI2_6_1E3, CHI2_6_1E2 = 22.458, 16.812  # chi2 upper points on 6 dof


def group_chi2(rng, b_var, w_var, n_fillings, n_photos, weigh_by_fillings, n_views=4):
    chi2 = 0.0
    for _ in range(2):
        fills, views = [], []
        for _ in range(n_fillings):
            b = rng.gauss(0, math.sqrt(b_var))
            vs = [b + rng.gauss(0, math.sqrt(w_var)) for _ in range(n_views)]
            views += vs
            fills.append(sum(vs) / n_views)
        m = sum(fills) / n_fillings
        se2 = sum((x - m) ** 2 for x in fills) / (n_fillings - 1) / n_fillings
        vm = sum(views) / len(views)
        vvar = sum((x - vm) ** 2 for x in views) / (len(views) - 1)
        ph = [rng.gauss(0, math.sqrt(b_var)) + rng.gauss(0, math.sqrt(w_var)) for _ in range(n_photos)]
        pm = sum(ph) / n_photos
        pvar = sum((x - pm) ** 2 for x in ph) / (n_photos - 1)
        nu = n_fillings - 1 if weigh_by_fillings else len(views) - 1
        heap_var = (nu * vvar + (n_photos - 1) * pvar) / (nu + n_photos - 1)
        chi2 += sum((x - m) ** 2 for x in ph) / (heap_var + se2)
    return chi2


def main():
    trials = int(sys.argv[1]) if len(sys.argv) > 1 else 100000
    rng = random.Random(1)
    print("B      W      fillings  weigh-by   rate@1e-3  rate@1e-2")
    # (1.0, 0.82): 300 pellets, 4-view means spread by 1.0 deg and views by 1.35; then views of a
    # filling nearly independent, and nearly identical.
    for b_var, w_var in [(1.0, 0.82), (0.3, 1.5), (1.8, 0.02)]:
        for n_fillings in (3, 8):
            for by_fillings in (False, True):
                n3 = n2 = 0
                for _ in range(trials):
                    c = group_chi2(rng, b_var, w_var, n_fillings, 3, by_fillings)
                    n3 += c > CHI2_6_1E3
                    n2 += c > CHI2_6_1E2
                print(f"{b_var:<6} {w_var:<6} {n_fillings:<9} {'fillings' if by_fillings else 'views':<10}"
                      f" {n3 / trials:<10.4f} {n2 / trials:.4f}", flush=True)


if __name__ == "__main__":
    main()
