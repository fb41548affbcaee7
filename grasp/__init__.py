"""Grasp point search, alignment and frame transfer (paper Sections III.D-E).

- `grasp.plan`: ``plan_grasp(fibers, params, calib) -> GraspResult``, ``grasp_to_json`` for
  result.json's ``grasp`` object, and ``reference_graspable`` for truth.json's ``graspable``.
- `grasp.params`: ``GraspParams``, Table I's grasp thresholds.
- `grasp.search`: the exact pruned search and its brute-force reference.
- `grasp.conditions`: candidate sets (Eqs. 6-7), β angles and condition margins.
- `grasp.align`: the stage turn (Eqs. 8-9), its model about the stage axis, centring.
- `grasp.transfer`: frame transfer (Eqs. 10-11) and gripper targets.
- `grasp.validate`: checks of a plan against true centrelines.
"""
