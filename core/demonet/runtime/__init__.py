"""The runtime: what runs the stages as threads and processes over the bus, and no use case. The bus
(:mod:`.bus`), the runners, one a stage (:mod:`.runners`; ``demonet.stage`` is their old name), the plugin
manager and the core's own plugin (:mod:`.plugins`, :mod:`.builtin`), the guard around plugin calls
(:mod:`.guard`), the executor and its journal (:mod:`.executor`, :mod:`.journal`), launch and remote
execution (:mod:`.launch`, :mod:`.remote`), the router's access control (:mod:`.acl`), the watcher that puts a
one-process command's plans on a cell (:mod:`.watch`) and MCAP recording and replay of the bus
(:mod:`.record`: ``learn --record`` and the ``mcap`` source use it). Imports the contract, the domain and
perception."""
