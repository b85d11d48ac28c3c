"""The contract: all that every stage, plugin and client of a cell sees. The messages (:mod:`.messages`), the
key-space (:mod:`.keyspace`), the stages' declarations (:mod:`.stages`), the stage protocols and a robot's
capabilities (:mod:`.interfaces`), the hook specs (:mod:`.hookspecs`) and the wire format derived from them
(:mod:`.wire`: docs/wire.md and the shipped JSON Schemas). The lowest layer: it imports no other."""
