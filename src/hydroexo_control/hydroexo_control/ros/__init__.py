"""ROS 2 glue shared by the nodes: topic names and QoS, message conversions, stamp synchronisation,
declared/validated node parameters, and the process main loop. No control logic lives here."""
