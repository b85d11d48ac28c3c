"""The suite's order: the longest test files first, so that `make test`'s two processes (pytest-xdist, a file
to a process, handed out in collection order) finish together instead of one waiting on the other's last
long file. The weights are the files' measured minutes on this machine (`make test` prints the slowest
tests); a file not named keeps its place after them. Only the order changes: every test still runs."""

LONGEST_FIRST = [  # roughly the heaviest first
    "tests/test_conditions.py",
    "tests/test_pipeline.py",
    "plugins/robot_jaco/tests/test_jaco_imitate.py",
    "tests/test_looks.py",
    "plugins/vision_som/tests/test_vision.py",
    "plugins/robot_dmcontrol/tests/test_generalize.py",
    "tests/test_goals.py",
    "tests/test_netns.py",
    "tests/test_authoring.py",
    "tests/test_replay.py",
    "tests/test_restart.py",
    "plugins/robot_dmcontrol/tests/test_simulation.py",
    "tests/test_robustness.py",
    "tests/test_recovery.py",
    "tests/test_lifted.py",
    "tests/test_imitate.py",
]


def pytest_collection_modifyitems(session, config, items):
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}

    def key(item):
        path = item.nodeid.split("::", 1)[0]
        return rank.get(path, len(rank))

    items.sort(key=key)  # (a stable sort: within a file, and among the files not named, the order is kept)
