"""rclpy nodes of the controller side: intent (high level), motion (differentiator + low level),
monitor (status, recording, summary). Each wraps the pure objects of :mod:`hydroexo_control.controllers`.
The plant node lives in :mod:`hydroexo_sim.plant_node`."""
