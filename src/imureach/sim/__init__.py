"""The simulated world: a person reaching (body, arm, motion), the bands' IMU signals, and what a lab
would record of it (the band on a serial port, motion capture, guided sessions) (docs/simulator.md)."""
