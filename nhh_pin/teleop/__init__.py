"""Teleoperation: the nHH as the master of a simulated laparoscopic tele-surgery system."""
