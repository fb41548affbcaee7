"""The modules each stage's pool workers run on, imported once in the pool's server.

Kept apart from the stages, whose modules are the heavy ones: ``detect --dataset`` starts the
server with these before it imports anything heavy itself (`recon.parallel.start_server`), so
the server's imports run beside the command's own start-up.
"""

DETECT = ("workbench.detection", "recon._jit_ready")
"""Detection and grasp planning of a bond (`workbench.detection.DetectWork`)."""
