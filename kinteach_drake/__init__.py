"""kinteach_drake: kinesthetic teaching with contact transitions and
time-optimized execution for the Franka Research 3, built on Drake.

Data flow: teach (controllers, operator, scenarios) -> record (recording) ->
detect contacts (contacts) -> path (path) -> optimize (topp) -> execute.
"""

__version__ = "0.1.0"
