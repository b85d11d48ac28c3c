"""Perception: where frames come from and what is seen in them. The file and camera sources (:mod:`.sources`:
videos, stills, live cameras) and the vision toolkit (:mod:`.vision`: segmenting, tracking, ``demonet look``'s
overlays) that vision plugins build on. Imports the contract and the domain."""
