from drake_leap.hardware.bus import *  # noqa: F401,F403  (temporary)
