"""demonet.testing is a pytest plugin (entry point pytest11 'demonet'): its fixtures work in a third party's
test session, run here as one with pytester."""

from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"


def test_the_fixtures_work_in_a_plugin_authors_own_test_session(pytester):
    pytester.makepyfile(test_mine=f'''
        from pathlib import Path

        from demonet import messages as m


        def test_bus_and_endpoint(demonet_bus, demonet_endpoint):
            assert demonet_endpoint.startswith("tcp/127.0.0.1:")
            inbox = demonet_bus.subscribe(demonet_bus.keys.net)
            demonet_bus.publisher(demonet_bus.keys.net).put(m.NetMsg(revision=1, places=[], transitions=[]))
            assert inbox.get(timeout=5) is not None


        def test_paper_cases(paper):
            from demonet.learner import PaperLearner

            lr = PaperLearner()
            lr.learn(paper.two_block_exact())
            assert (len(lr.net.places), len(lr.net.transitions)) == (5, 2)


        def test_run_stage_on_a_recording(run_stage):
            out = run_stage("vision", "som", Path({str(DATA / "2block-exact.mcap")!r}))
            assert [o.segment.object for o in out["observations"] if o.segment] == ["red", "blue"]
            assert out["errors"] == 0


        def test_demonet_cmd(demonet_cmd):
            import subprocess

            assert subprocess.run([*demonet_cmd, "plugins", "--check"], capture_output=True).returncode == 0
    ''')
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=4)


def test_a_failing_plugin_test_fails(pytester):
    """The fixtures do not hide a failure: a wrong expectation about a recording fails."""
    pytester.makepyfile(test_wrong=f'''
        from pathlib import Path


        def test_expects_too_much(run_stage):
            out = run_stage("vision", "som", Path({str(DATA / "2block-exact.mcap")!r}))
            assert len([o for o in out["observations"] if o.segment]) == 5
    ''')
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(failed=1)
