"""The live web dashboard: display reduction (:mod:`.reduction`), the fleet's received state
(:mod:`.fleet`), the web server (:mod:`.server`) and the page (``static/``); the node is
:mod:`gear_monitor.nodes.dashboard_node`. Importing this package imports nothing heavy."""

#: Where the page is served unless ``--host`` / ``--port`` say otherwise.
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
