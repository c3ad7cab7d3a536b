"""extract: shape vectors from MCAP recordings (marker detection, registration, fusion).

The stage reads a recording sample by sample, registers every camera in the cube frame from
the reference markers on the cube's walls, finds the robot's markers in every frame, turns
them into 3-D points with depth and PnP, fuses them across frames and cameras, and writes the
shared shape table (:mod:`pipeline.table`). Simulator ground truth never enters this package.
"""
