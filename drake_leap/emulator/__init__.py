from drake_leap.emulator.chain import *  # noqa: F401,F403  (temporary)
