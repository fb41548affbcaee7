"""Rig drivers (SmarAct MCS, Navitar zoom, cameras), protocol emulators and the simulated rig.

No vision: ``rig`` imports nothing from ``recon``, ``grasp`` or ``workbench``. See docs/rig.md.
"""
