"""The domain: what demonet knows of tasks, independent of processes and the bus. The Petri net and its
reachability (:mod:`.petri`), the learners (:mod:`.learner`, the paper's five steps; :mod:`.lifted`, moves with
their locations as parameters), the model folder (:mod:`.model`, :mod:`.modelio`, the motion stage's log
:mod:`.motionlog`), PNML and PDDL (:mod:`.pnml`, :mod:`.pddl`), the planning kit (:mod:`.planning`), the net's
pictures (:mod:`.draw`) and crash-safe file writing (:mod:`.files`). Imports only the contract."""
