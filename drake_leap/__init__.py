"""drake_leap: sensorless stiffness perception on a LEAP hand finger, as Drake systems."""
