"""The simulation and evaluation kit, in the core for now (issue #30 item 6 takes it out, into a distribution of
its own or the simulator plugin): the arm model (:mod:`.arm`), the webcam conditions (:mod:`.conditions`), the
drawn renderer (:mod:`.drawn`), scenarios and layouts (:mod:`.scenario` with its YAML files in ``scenarios/``,
:mod:`.layouts`), the paper's test cases (:mod:`.paper_cases`), net families (:mod:`.netfamilies`), vision checks
(:mod:`.visioncheck`), the simulated demonstrator's corrections (:mod:`.recovery`) and ``demonet demo``, the
paper's section V end to end (:mod:`.demo`). Above the use cases; no lower layer imports it."""
