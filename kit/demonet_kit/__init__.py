"""demonet-kit: the simulation and evaluation kit, outside the core (which holds only what every deployment
runs). The NAO-style arm's model shared by the simulator and the hardware bridge (:mod:`.arm`), the webcam
conditions (:mod:`.conditions`), the drawn renderer (:mod:`.drawn`), scenarios and layouts (:mod:`.scenario`
with its YAML files in ``scenarios/``, :mod:`.layouts`), the paper's test cases (:mod:`.paper_cases`), net
families (:mod:`.netfamilies`), vision checks (:mod:`.visioncheck`), the simulated demonstrator's corrections
(:mod:`.recovery`) and ``demonet demo``, the paper's section V end to end (:mod:`.demo`). A demonet plugin too
(:mod:`.hooks`): it adds the commands ``demonstrate`` and ``demo`` and films ``imitate --corrections auto``'s
corrections. Its old paths in the core (``demonet.kit.*``, ``demonet.scenario``, ...) still import it."""
