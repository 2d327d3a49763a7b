"""The rclpy nodes, thin adapters around pure objects: plant (the simulator of :mod:`hydroexo_sim`,
a stand-in for the hardware driver), intent (high level), motion (differentiator + low level),
monitor (status, recording, summary); :mod:`.compose` hosts several in one process."""
