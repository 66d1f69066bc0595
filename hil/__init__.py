"""Hardware in the loop over CAN (python-can). Not built yet: see the HIL issue."""
