"""Defaults of the recorder and player nodes, pure Python (their command lines' ``--help`` states
them without importing rclpy)."""

#: Recorder subscription history depth: more than the one-second burst the simulator's own
#: publishers keep, for any of its topics (the per-revolution ones reach 334 a second at the
#: highest speed). Memory is used only while messages wait, up to depth x message size.
RECORDER_QUEUE_DEPTH = 1000
#: ``--clock`` given without a rate.
PLAYER_CLOCK_HZ = 100.0
#: Writer history depth of the player's publishers.
PLAYER_QUEUE_DEPTH = 100
#: Wait after creating the publishers, so that subscribers are matched before the first message.
PLAYER_DELAY_S = 0.5
#: ROS 2's own topics: logging and parameter changes of every node. Neither the recorder (without
#: a topic list) records them nor the player (without one) republishes them: replayed, they would
#: pose as parameter changes and log lines of nodes that are not running. Named explicitly, they
#: are recorded and played.
ROS_INFRASTRUCTURE_TOPICS = ("/rosout", "/parameter_events")
#: The simulated-time topic a ``use_sim_time`` node follows (the player publishes it with
#: ``--clock``; the recorder reads it to log simulated reception times).
CLOCK_TOPIC = "/clock"
