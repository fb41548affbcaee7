"""Device emulators speaking the MCS and Navitar protocols over a real pty or TCP link.

Run ``python -m rig.emulate --help``. Behaviour follows the published protocols
(docs/rig-protocol.md), not our driver.
"""
