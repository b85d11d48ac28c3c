"""DMPs side by side with movement_primitives and pydmps, and the motion stage's per-motion cost (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/motion.py

Part 1, the same 3-D minimum-jerk trajectory of 200 samples over 1 s (a 1 m-scale motion), 20 basis
functions: fit time, rollout time, reproduction RMSE, and RMSE against the minimum-jerk trajectory
between new endpoints (median of 20 runs each). Part 2: fit + identify + generate for one new motion
with 10, 100 and 1000 motions already in the library (median of 20).
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

T = 200
START, GOAL = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.5, 0.3])
NEW_START, NEW_GOAL = np.array([0.2, -0.3, 0.1]), np.array([-0.6, 0.4, 0.1])


def minjerk(a, b, n=T):
    x = np.linspace(0, 1, n)[:, None]
    return a + (b - a) * (10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5)


def rmse(a, b):
    return float(np.sqrt(((a - b) ** 2).sum(axis=1).mean()))


def timed(fn, reps=20):
    out, times = None, []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times) * 1000


def ours():
    from demonet_motion_dmp_ap.dmp import DMP

    y = minjerk(START, GOAL)
    dmp, fit_ms = timed(lambda: DMP.fit(y, 1.0, n_basis=20))
    rep, roll_ms = timed(lambda: dmp.rollout())
    new = dmp.rollout(NEW_START, NEW_GOAL)
    return fit_ms, roll_ms, rmse(rep, y), rmse(new, minjerk(NEW_START, NEW_GOAL))


def movement_primitives(smooth: bool):
    from movement_primitives.dmp import DMP

    y = minjerk(START, GOAL)
    t = np.linspace(0, 1, T)

    def fit():
        d = DMP(n_dims=3, execution_time=1.0, dt=1 / (T - 1), n_weights_per_dim=20, smooth_scaling=smooth)
        d.imitate(t, y)
        return d

    d, fit_ms = timed(fit)

    def roll():
        d.configure(start_y=START, goal_y=GOAL)
        return d.open_loop()[1]

    rep, roll_ms = timed(roll)
    d.configure(start_y=NEW_START, goal_y=NEW_GOAL)
    new = d.open_loop()[1]
    n = min(len(rep), T)
    return fit_ms, roll_ms, rmse(rep[:n], y[:n]), rmse(new[:n], minjerk(NEW_START, NEW_GOAL)[:n])


def pydmps():
    import pydmps.dmp_discrete

    y = minjerk(START, GOAL)

    def fit():
        d = pydmps.dmp_discrete.DMPs_discrete(n_dmps=3, n_bfs=20, dt=1 / T)
        d.imitate_path(y_des=y.T.copy())
        return d

    d, fit_ms = timed(fit)

    def roll():
        d.y0, d.goal = START.copy(), GOAL.copy()
        d.reset_state()
        return d.rollout(timesteps=T)[0]

    rep, roll_ms = timed(roll)
    d.y0, d.goal = NEW_START.copy(), NEW_GOAL.copy()
    d.reset_state()
    new = d.rollout(timesteps=T)[0]
    return fit_ms, roll_ms, rmse(rep, y), rmse(new, minjerk(NEW_START, NEW_GOAL))


def library_cost():
    from demonet import messages as msg
    from demonet_motion_dmp_ap.library import DmpApMotion

    rng = np.random.default_rng(0)
    starts = [(-3.0, 0.5, 0.0, 0.5), (3.0, 0.5, 0.0, 1.5), (0.0, 0.5, 0.15, 0.5), (3.0, 1.5, 0.6, 0.5)]

    def segment(i):
        sx, sy, gx, gy = starts[i % len(starts)]
        a = np.array([sx, sy]) + rng.normal(0, 0.05, 2)
        b = np.array([gx, gy]) + rng.normal(0, 0.05, 2)
        y = minjerk(a, b, 40)
        y[:, 1] += (1.2 if abs(gx - sx) > 0.5 else 0.05) * np.sin(np.pi * np.linspace(0, 1, 40))
        return msg.MotionSegment(object="x", changes=[], trajectory=[
            msg.TrajectoryPoint(k / 30, float(p[0]), float(p[1])) for k, p in enumerate(y)])

    rows = []
    for n in (10, 100, 1000):
        mot = DmpApMotion({})
        for i in range(n):
            mot.identify(segment(i), "lib", i)
        times = []
        for j in range(20):
            seg = segment(j)
            t0 = time.perf_counter()
            ev = mot.identify(seg, "new", j)
            mot.generate(ev.kind, [0.1, 0.0, 0.05], [-0.1, 0.0, 0.10], samples=80)
            times.append(time.perf_counter() - t0)
            mot.lib.motions.pop()  # keep the library at n
        rows.append((n, statistics.median(times) * 1000, len(mot.kinds())))
    return rows


def library_worst_case(full_ap: int | None = None):
    """Identify a motion unlike any stored one (no fast join: AP runs), by library size: the library holds
    motions of random shapes; the new one is random too."""
    from demonet import messages as msg
    from demonet_motion_dmp_ap.library import DmpApMotion

    rng = np.random.default_rng(1)

    def segment():
        a, b = rng.uniform(-4, 4, 2), rng.uniform(-4, 4, 2)
        y = minjerk(a, b, 40)
        y[:, 1] += rng.uniform(-2, 2) * np.sin(np.pi * np.linspace(0, 1, 40) * rng.integers(1, 4))
        return msg.MotionSegment(object="x", changes=[], trajectory=[
            msg.TrajectoryPoint(k / 30, float(p[0]), float(p[1])) for k, p in enumerate(y)])

    rows = []
    for n in (10, 100, 400, 1000):
        mot = DmpApMotion({})
        if full_ap is not None:
            mot.lib.full_ap = full_ap
        for i in range(n):
            mot.identify(segment(), "lib", i)
        times, joins = [], mot.lib.fast_joins
        for j in range(20):
            seg = segment()
            dmp = mot.fit(seg.trajectory)  # the fit is the same at any size: time the identification
            from demonet_motion_dmp_ap.kinds import Motion

            motion = Motion("new", j, "x", dmp, mot.features(dmp), "")
            t0 = time.perf_counter()
            mot.lib.add(motion)
            times.append(time.perf_counter() - t0)
            mot.lib.motions.pop()
        rows.append((n, statistics.median(times) * 1000, len(mot.kinds()), mot.lib.fast_joins - joins))
    return rows


def main() -> int:
    print("3-D minimum-jerk, 200 samples, 20 basis functions; RMSE in metres on a ~1.2 m motion (medians of 20)")
    print(f"{'implementation':<34}{'fit ms':>9}{'rollout ms':>12}{'repro RMSE':>12}{'new-goal RMSE':>15}")
    if "--library" in sys.argv:
        rows = []
    else:
        rows = [("demonet (Hoffmann + frame transform)", ours)]
        rows += [("movement_primitives", lambda: movement_primitives(False)),
                 ("movement_primitives smooth_scaling", lambda: movement_primitives(True)),
                 ("pydmps", pydmps)]
    for name, fn in rows:
        try:
            f, r, rep, new = fn()
            print(f"{name:<34}{f:>9.3f}{r:>12.3f}{rep:>12.5f}{new:>15.5f}")
        except ImportError as exc:
            print(f"{name:<34}  not installed ({exc.name}): pip install -e '.[bench]'")
    print("\nidentifying a motion unlike any stored (AP runs), by library size (median of 20)")
    old = dict((n, ms) for n, ms, _k, _j in library_worst_case(full_ap=10**9))
    for n, ms, kinds, joins in library_worst_case():
        print(f"  {n:>5} motions ({kinds} kinds, {joins}/20 fast joins): {ms:.2f} ms "
              f"(AP over the whole library: {old[n]:.2f} ms)")
    print("\nfit + identify + generate of one new motion, by library size (median of 20)")
    for n, ms, kinds in library_cost():
        print(f"  {n:>5} motions in the library ({kinds} kinds): {ms:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
