"""Rig drivers (SmarAct MCS, Navitar zoom), protocol emulators and the run executor. No vision."""
