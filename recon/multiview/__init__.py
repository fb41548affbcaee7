"""Multi-view reconstruction of a rotary-stage sweep, to cross-check the stereo skeleton.

`views` turns the calibration and the stage angles into one camera matrix per image,
`tracks` follows each fibre of the reference view (C1 at angle 0) through the other views
along their epipolar lines, `triangulate` solves every track over all its views, and
`reconstruct` chains them into 3D centrelines; `colmap` is the pycolmap edge (a
Reconstruction with the known rig poses, bundle adjustment of the points with every pose and
intrinsic held).
"""
