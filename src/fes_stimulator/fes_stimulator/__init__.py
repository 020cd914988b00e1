"""ScienceMode1/2 RehaStim drivers, safety envelope and device emulator."""
