"""DMP accuracy, generation to new goals, and motion kinds by affinity propagation."""

import numpy as np
import pytest

from demonet import messages as m
from demonet_motion_dmp_ap.library import DmpApMotion
from demonet_motion_dmp_ap.dmp import DMP, minimum_jerk

T = 200


def arc(start, goal, height, samples=T):
    """Rest-to-rest lifted arc: minimum-jerk along the line, a sin^2 bump on the last axis."""
    y = minimum_jerk(np.asarray(start, float), np.asarray(goal, float), samples)
    x = np.linspace(0, 1, samples)
    y[:, -1] += height * np.sin(np.pi * x) ** 2
    return y


def tap(start, samples=T):
    y = np.tile(np.asarray(start, float), (samples, 1))
    x = np.linspace(0, 1, samples)
    y[:, 0] += 0.15 * (10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5)
    y[:, -1] += 0.05 * np.sin(np.pi * x) ** 2
    return y


def extent(y):
    return float(np.linalg.norm(y.max(0) - y.min(0)))


def rmse(a, b):
    return float(np.sqrt(((a - b) ** 2).sum(1).mean()))


@pytest.mark.parametrize("traj", [
    minimum_jerk(np.zeros(3), np.array([1.0, 0.4, -0.2]), T),
    arc([0.0, 0.0], [2.0, 1.0], 1.5),
    arc([0.0, 0.0, 0.0], [0.5, -0.3, 0.0], 0.2),
    tap([1.0, 0.0]),
], ids=["minjerk-3d", "arc-2d", "arc-3d-same-height", "tap"])
def test_a_fitted_dmp_reproduces_its_demonstration(traj):
    dmp = DMP.fit(traj, 2.0)
    assert rmse(dmp.rollout(), traj) < 0.01 * extent(traj)


def test_generation_to_a_new_goal_ends_there_and_keeps_the_shape():
    demo = arc([0.0, 0.0], [2.0, 0.0], 1.0)
    dmp = DMP.fit(demo, 1.5)
    start, goal = np.array([3.0, 0.5]), np.array([5.5, 1.5])
    out = dmp.rollout(start, goal)
    ext = extent(demo)
    assert np.linalg.norm(out[-1] - goal) < 0.005 * ext
    # the shape in the start->goal frame is the exemplar's
    def normalise(y):
        d = y[-1] - y[0]
        ang = -np.arctan2(d[1], d[0])
        r = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        return ((y - y[0]) @ r.T) / np.linalg.norm(d)
    assert rmse(normalise(out), normalise(demo)) < 0.02


def test_start_and_goal_sharing_a_coordinate_do_not_blow_up():
    # carried along the table: starts and ends at the same height (pydmps issue #5)
    demo = arc([0.0, 0.0], [2.0, 0.0], 1.0)
    dmp = DMP.fit(demo, 1.0)
    assert np.abs(dmp.w).max() < 100
    out = dmp.rollout(np.array([0.0, 0.0]), np.array([-1.0, 0.0]))
    assert np.abs(out[:, 1]).max() < 1.0 and abs(out[:, 1].max() - 0.5) < 0.05  # half the lift for half the way
    assert np.linalg.norm(out[-1] - [-1.0, 0.0]) < 0.005 * 2
    mj = minimum_jerk(np.zeros(3), np.array([1.0, 0.0, 0.0]), T)  # new goal: min-jerk between new endpoints
    new = DMP.fit(mj, 1.0).rollout(np.array([0.2, 0.1, 0.3]), np.array([0.2, 0.9, 0.3]))
    assert rmse(new, minimum_jerk(np.array([0.2, 0.1, 0.3]), np.array([0.2, 0.9, 0.3]), T)) < 1e-3


def test_noisy_tracking_is_smoothed_before_fitting():
    rng = np.random.default_rng(0)
    clean = arc([0.0, 0.0], [2.0, 1.0], 1.0)
    noisy = clean + rng.normal(0, 0.01, clean.shape)
    dmp = DMP.fit(noisy, 2.0)
    assert rmse(dmp.rollout(), clean) < 0.01 * extent(clean)


def segment(obj, traj, duration=1.5, before=("L", "none"), after=("C", "none")):
    t = np.linspace(0, duration, len(traj))
    return m.MotionSegment(object=obj, trajectory=[m.TrajectoryPoint(float(a), float(b), float(c))
                                                   for a, (b, c) in zip(t, traj)],
                           changes=[m.ObjectChange(obj, m.State(*before), m.State(*after))])


def identify_all(motion, segs):
    return [motion.identify(s, "demo", i).kind for i, s in enumerate(segs)]


def test_same_motion_by_another_block_or_offset_is_the_same_kind():
    rng = np.random.default_rng(1)
    motion = DmpApMotion({})
    segs = []
    for i in range(6):
        s0 = np.array([-2.0, 0.0]) + rng.normal(0, 0.08, 2) * [1, 0]
        g = np.array([0.0, 0.0]) + rng.normal(0, 0.08, 2) * [1, 0]
        segs.append(segment(f"b{i}", arc(s0, g, 1.0 + rng.normal(0, 0.1), samples=int(40 + 10 * i)),
                            duration=1.0 + 0.2 * i))
    kinds = identify_all(motion, segs)
    assert len(set(kinds)) == 1


def test_direction_end_height_and_taps_are_different_kinds():
    motion = DmpApMotion({})
    segs = [
        segment("red", arc([-2.0, 0.0], [0.0, 0.0], 1.0)),       # L -> C
        segment("blue", arc([2.0, 0.0], [0.0, 1.0], 1.0)),       # R -> on top of C
        segment("green", arc([-2.05, 0.0], [0.02, 0.0], 1.1)),   # L -> C again, another block
        segment("green", tap([0.0, 0.0])),                       # the tap
        segment("red", arc([2.0, 1.0], [0.6, 0.0], 0.8)),        # down from a stack
        segment("blue", arc([2.02, 0.0], [-0.02, 1.0], 1.0)),    # on top again
    ]
    kinds = identify_all(motion, segs)
    assert kinds[0] == kinds[2] and kinds[1] == kinds[5]
    assert len({kinds[0], kinds[1], kinds[3], kinds[4]}) == 4
    assert kinds == ["m1", "m2", "m1", "m3", "m4", "m2"]


def test_kind_ids_never_change_as_motions_arrive():
    motion = DmpApMotion({})
    first = [motion.identify(segment("a", arc([-2.0, 0.0], [0.0, 0.0], 1.0)), "d", 0).kind,
             motion.identify(segment("b", arc([2.0, 0.0], [0.0, 1.0], 1.0)), "d", 1).kind]
    # motions in between that would pull a cluster around
    for i in range(2, 12):
        x = -2.0 + 0.4 * i
        motion.identify(segment("c", arc([x, 0.0], [x + 1.0, 0.0], 0.5)), "d", i)
    assert [x.kind for x in motion.lib.motions[:2]] == first == ["m1", "m2"]
    assert motion.identify(segment("a", arc([-2.0, 0.0], [0.0, 0.0], 1.0)), "e", 0).kind == "m1"


def test_affinity_propagation_that_does_not_converge_falls_back_to_the_nearest_kind():
    motion = DmpApMotion({"max_iter": 1, "damping": 0.99})
    kinds = identify_all(motion, [segment("a", arc([-2.0, 0.0], [0.0, 0.0], 1.0)),
                                  segment("b", arc([2.0, 0.0], [0.0, 1.0], 1.0)),
                                  segment("c", arc([-2.0, 0.0], [0.0, 0.0], 1.05))])
    assert motion.lib.fallbacks >= 1
    assert kinds[0] == kinds[2] != kinds[1]


def test_library_saves_and_loads_and_generates_the_exemplar(tmp_path):
    motion = DmpApMotion({})
    identify_all(motion, [segment("a", arc([-2.0, 0.0], [0.0, 0.0], 1.0)),
                          segment("b", arc([2.0, 0.0], [0.0, 1.0], 1.0))])
    motion.save(tmp_path)
    again = DmpApMotion({"model_dir": str(tmp_path)})
    assert again.kinds() == ["m1", "m2"]
    out = again.generate("m2", [1.0, 0.0], [-1.0, 1.0], samples=50)
    assert out.shape == (50, 2) and np.linalg.norm(out[-1] - [-1.0, 1.0]) < 0.02
    out3 = again.generate("m1", [0.3, 0.1, 0.05], [0.0, -0.1, 0.10], samples=60)
    assert out3.shape == (60, 3) and np.linalg.norm(out3[-1] - [0.0, -0.1, 0.10]) < 0.005
    assert out3[:, 2].max() > 0.2  # lifted on the way, like the exemplar
    with pytest.raises(KeyError, match="not in the motion library"):
        again.generate("m9", [0, 0], [1, 1])


def test_on_a_recorded_stream_the_three_moves_are_three_kinds(run_stage):
    from pathlib import Path

    data = Path(__file__).resolve().parents[3] / "tests" / "data" / "3block-exact.mcap"
    out = run_stage("motion", "dmp-ap", data)
    events = [e for e in out["motions"] if isinstance(e, m.MotionEvent)]
    assert [e.object for e in events] == ["red", "blue", "green"]
    assert len({e.kind for e in events}) == 3


def test_a_library_of_thirty_motions_gets_its_pinned_kinds():
    """Thirty motions of six moves, from clear members to motions between kinds, with tracking noise and
    human timing: half join a kind at once, half are placed by affinity propagation over the library. Its
    kinds and exemplars are pinned, so that a change to the smoothing, the features or AP that moves a kind
    shows here (the numpy AP and Savitzky-Golay here, and scikit-learn's and SciPy's, give these)."""
    rng = np.random.default_rng(11)
    moves = [([-2.0, 0.0], [0.0, 0.0], 1.0), ([2.0, 0.0], [0.0, 1.0], 1.0), ([2.0, 1.0], [0.6, 0.0], 0.8),
             ([0.0, 0.0], [-2.0, 0.0], 1.0), ([0.0, 0.0], [0.15, 0.0], 0.05), ([-1.0, 0.0], [1.0, 0.0], 0.4)]
    motion = DmpApMotion({})
    for i in range(30):
        s0, g, h = moves[int(rng.integers(len(moves)))]
        scatter = rng.uniform(0.02, 0.4)
        y = arc(np.add(s0, rng.normal(0, scatter, 2)), np.add(g, rng.normal(0, scatter, 2)), h + rng.normal(0, scatter),
                int(rng.integers(25, 120)))
        y += rng.normal(0, 0.01, y.shape)
        t = np.linspace(0, float(rng.uniform(0.6, 2.5)), len(y))
        motion.identify(m.MotionSegment(object="b", changes=[], trajectory=[
            m.TrajectoryPoint(float(a), float(b), float(c)) for a, (b, c) in zip(t, y)]), "d", i)
    assert [x.kind for x in motion.lib.motions] == [
        "m1", "m2", "m3", "m1", "m1", "m4", "m5", "m6", "m1", "m3", "m7", "m4", "m8", "m2", "m1", "m7", "m3",
        "m6", "m3", "m1", "m1", "m1", "m2", "m1", "m1", "m7", "m1", "m6", "m4", "m9"]
    assert motion.lib.exemplars == {"m1": 20, "m2": 13, "m3": 16, "m4": 28, "m5": 6, "m6": 7, "m7": 10, "m8": 12,
                                    "m9": 29}
    assert (motion.lib.fallbacks, motion.lib.fast_joins) == (0, 15)


def test_affinity_propagation_says_when_it_did_not_converge_and_shows_no_warning():
    import warnings

    from demonet_motion_dmp_ap import _helper
    from demonet_motion_dmp_ap.libs import affinity_propagation

    x = np.array([[0.0, 0.0], [0.1, 0.0], [3.0, 0.0], [3.1, 0.2]])
    s = -((x[:, None] - x[None]) ** 2).sum(-1)
    pref = -1.0 * (1.0 + 0.05 * np.arange(4) / 4)  # as the library has it: falling with arrival order
    for ap in (affinity_propagation, _helper.affinity_propagation):  # through libs (however it runs), and itself
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a warning shown would fail the test
            centres, labels, converged = ap(s, pref, damping=0.7, max_iter=400, convergence_iter=30)
            assert converged and list(centres) == [0, 2] and list(labels) == [0, 0, 1, 1]
            assert not ap(s, pref, damping=0.99, max_iter=1, convergence_iter=30)[2]
            same = np.zeros((3, 3))  # every similarity and preference equal: every motion its own exemplar
            assert ap(same, np.full(3, 1.0), damping=0.7, max_iter=400, convergence_iter=30)[2]


def test_the_fits_smoothing_is_scipys_savitzky_golay():
    """SciPy's coefficients applied as ``savgol_filter(mode="interp")`` applies them give its output (to
    1e-7 of the signal's range: its edges come from an unnormalised polyfit, ill-conditioned on a
    31-sample window, the coefficients from a centred least-squares fit)."""
    from scipy import signal

    from demonet_motion_dmp_ap.libs import savgol_filter

    rng = np.random.default_rng(2)
    for t in (8, 9, 20, 40, 101, 200):
        y = np.cumsum(rng.normal(size=(t, 3)), axis=0)
        win = min(max(7, int(0.15 * t) | 1), t if t % 2 else t - 1)
        order = min(5, win - 2)
        for der in (0, 1, 2):
            ref = signal.savgol_filter(y, win, order, deriv=der, delta=0.03, axis=0, mode="interp")
            got = savgol_filter(y, win, order, deriv=der, delta=0.03)
            assert np.abs(ref - got).max() <= 1e-7 * np.abs(ref).max() + 1e-12, (t, der)


LEARN_WITHOUT_IMPORTING = """import os, signal, sys
from demonet_motion_dmp_ap import libs
from demonet_motion_dmp_ap.library import DmpApMotion
from test_motion import arc, identify_all, segment
robot = DmpApMotion({{"model_dir": {model!r}, "learn": False}})
robot.generate("m2", [1.0, 0.0], [-1.0, 1.0], samples=50)
print("robot", libs._proc is not None, libs._imported, "sklearn" in sys.modules, "scipy.signal" in sys.modules)
motion = DmpApMotion({{"shared_process": {mode!r} != "own-process"}})
if {mode!r} == "helper-killed":
    os.kill(libs._proc.pid, signal.SIGKILL)
    libs._proc.wait()
kinds = identify_all(motion, [segment("a", arc([-2.0, 0.0], [0.0, 0.0], 1.0)),
                              segment("b", arc([2.0, 0.0], [0.0, 1.0], 1.0)),
                              segment("c", arc([-2.1, 0.0], [0.0, 0.1], 1.0))])
print("learner", libs._proc is not None, libs._imported, "sklearn" in sys.modules, "scipy.signal" in sys.modules,
      *kinds)
"""


@pytest.mark.parametrize("mode", ["helper", "helper-killed", "own-process"])
def test_a_learning_library_imports_scipy_and_scikit_learn_where_it_runs_and_a_robots_neither(tmp_path, mode):
    """A robot's library (``learn: false``) loads and generates without SciPy or scikit-learn. A learning one
    beside other stages in one process (``shared_process``) fits and clusters with them in its helper
    process, importing neither itself; when the helper is gone, the same calls run in the process itself,
    with the same kinds; with a process of its own, it imports them as it is made."""
    import subprocess
    import sys
    from pathlib import Path

    motion = DmpApMotion({"learn": False})
    identify_all(motion, [segment("a", arc([-2.0, 0.0], [0.0, 0.0], 1.0)),
                          segment("b", arc([2.0, 0.0], [0.0, 1.0], 1.0))])
    motion.save(tmp_path)
    code = LEARN_WITHOUT_IMPORTING.format(model=str(tmp_path), mode=mode)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).parent)
    assert out.returncode == 0, out.stderr
    robot, learner = out.stdout.splitlines()
    assert robot == "robot False False False False", out.stderr
    helper, here = {"helper": ("True", "False"), "helper-killed": ("True", "True"),
                    "own-process": ("False", "True")}[mode]
    thread = "True" if mode == "own-process" else "False"
    assert learner == f"learner {helper} {thread} {here} {here} m1 m2 m1", out.stderr


HELPER_FAULTS = """import os, signal, threading
import numpy as np
from demonet_motion_dmp_ap import _helper, libs
libs.start(helper=True)
# interrupted while the helper has not answered (it is held stopped, so the call is still waiting): an answer
# it gave late must never reach the next call. A real SIGINT wakes the wait; interrupt_main's flag was seen
# only after it, so a helper that imported fast let the call end first and the interrupt land outside it
# (SIGINT as KeyboardInterrupt whatever this process inherited: a test runner's worker may ignore it)
signal.signal(signal.SIGINT, signal.default_int_handler)
os.kill(libs._proc.pid, signal.SIGSTOP)
threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()
try:
    libs.call("savgol", 7, 5, 0)
except KeyboardInterrupt:
    pass
print("interrupted", libs._failed, np.allclose(libs.call("savgol", 9, 5, 1)[1], _helper.savgol(9, 5, 1)[1]))
libs._failed, libs._proc, libs._answered = False, None, False
libs.start(helper=True)
try:  # an exception raised in the helper is raised here as it was
    libs.affinity_propagation(np.full((3, 3), np.nan), np.zeros(3), damping=0.7, max_iter=10, convergence_iter=5)
except ValueError as e:
    print("raised", type(e).__name__, libs._failed)
os.kill(libs._proc.pid, signal.SIGSTOP)  # a helper that stops answering is given up
libs.ANSWER = 0.5
print("stopped", np.allclose(libs.call("savgol", 11, 5, 2)[2], _helper.savgol(11, 5, 2)[2]), libs._failed)
"""


def test_a_helper_interrupted_mid_call_failing_or_stopped_never_gives_a_wrong_answer():
    """An interrupted call gives the helper up (its late answer would be the next call's); an exception raised in
    the helper is raised as it was; a helper that stops answering is given up after ``ANSWER`` s; each time
    the calls go on in the process itself, with SciPy's values."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", HELPER_FAULTS], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:3] == ["interrupted True True", "raised ValueError False", "stopped True True"], \
        out.stdout + out.stderr


def test_the_rollouts_signal_steps_are_scipys():
    """The rollout's first-order hold and filter, written out in numpy (a robot imports no SciPy), are SciPy's."""
    from scipy import signal

    from demonet_motion_dmp_ap import dmp

    rng = np.random.default_rng(2)
    for k, d, tau, dt in [(150.0, 2 * np.sqrt(150.0), 1.0, 0.01), (150.0, 20.0, 2.3, 0.02), (80.0, 15.0, 0.7, 0.005)]:
        b, a, _ = signal.cont2discrete(([1 / tau ** 2], [1, d / tau, k / tau ** 2]), dt, method="foh")
        b2, a2 = dmp.foh_filter([1 / tau ** 2], [1, d / tau, k / tau ** 2], dt)
        assert np.allclose(np.ravel(b), b2, atol=1e-14) and np.allclose(np.ravel(a), a2, atol=1e-14)
        u = rng.normal(size=(300, 3))
        assert np.allclose(signal.lfilter(np.ravel(b), np.ravel(a), u, axis=0), dmp.lfilter(b2, a2, u), atol=1e-12)


def test_a_large_library_still_tells_the_kinds_apart_and_keeps_them():
    """Past ``full_ap`` motions a new one joins its nearest kind within the radius (no AP over the whole
    library): the paper's four moves, each demonstrated ten times with scatter, are still four kinds, a
    move of each kind joins it, and a motion unlike any starts a fifth."""
    rng = np.random.default_rng(3)
    moves = [([-2.0, 0.0], [0.0, 0.0], 1.0), ([2.0, 0.0], [0.0, 1.0], 1.0), ([2.0, 1.0], [0.6, 0.0], 0.8),
             ([0.0, 0.0], [-2.0, 0.0], 1.0)]
    motion = DmpApMotion({})
    kinds = {}
    for i in range(40):
        s0, g, h = moves[i % 4]
        ev = motion.identify(segment("b", arc(np.add(s0, rng.normal(0, 0.05, 2)), np.add(g, rng.normal(0, 0.05, 2)),
                                              h + rng.normal(0, 0.05))), "d", i)
        kinds.setdefault(i % 4, set()).add(ev.kind)
    assert len(motion.lib.motions) > motion.lib.full_ap
    assert all(len(k) == 1 for k in kinds.values()) and len({next(iter(k)) for k in kinds.values()}) == 4
    for j, (s0, g, h) in enumerate(moves):
        assert motion.identify(segment("c", arc(s0, g, h)), "e", j).kind == next(iter(kinds[j]))
    assert motion.identify(segment("c", tap([0.0, 0.0])), "e", 9).kind not in {next(iter(k)) for k in kinds.values()}
