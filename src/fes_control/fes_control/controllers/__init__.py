"""
The controllers of paper 002 as plain classes with the contract's controller API.

Open-loop standing-up and sitting-down ramps, the standing PID and Knee Extension Controller, the
On/Off and ONZOFF sitting-down controllers, each leg with its own parameters; ``factory`` builds
them from a ros__parameters mapping and ``switch`` runs the one of the current phase.
"""
