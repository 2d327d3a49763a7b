"""hydroexo_control: the cascade force controller of the 3-DOF hydraulic leg exoskeleton.

Layout: :mod:`.model` (the equations, one home), :mod:`.controllers` (pure-Python control laws),
:mod:`.experiments` (batch runner), :mod:`.nodes` (thin rclpy adapters), :mod:`.bringup` (launcher).
"""
__version__ = "0.1.0"
