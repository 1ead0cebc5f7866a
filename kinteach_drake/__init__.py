"""kinteach_drake: kinesthetic teaching with contact transitions and
time-optimized execution for the Franka Research 3, built on Drake.

One sub-package per stage of the data flow, each importing only from the
stages upstream of it:

- ``robot``: the FR3 model, its limits and kinematics, the shared world;
- ``teach``: the damping analysis, surfaces, controller, hand, teaching
  diagram (paper §IV);
- ``record``: demonstrations, their files, contact detection (§V-A);
- ``plan``: the path and the time-optimal parameterization (§V-B, §V-C);
- ``execute``: PD+ execution and the independent limit check (§V-D);
- ``experiments``: the paper's experiments; ``cli`` / ``commands``: the
  ``kinteach`` command.
"""

__version__ = "0.1.0"
