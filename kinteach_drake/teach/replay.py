"""Self-contained Meshcat replays: a recorded animation saved as one HTML
file (``Meshcat.StaticHtml()``) that opens in a browser with no server."""

from __future__ import annotations

import pathlib

import numpy as np

from kinteach_drake.fileio import atomic_output

# A view of the FR3 workspace from the front right, looking at the pipe.
CAMERA_POSITION = np.array([1.15, -0.95, 0.75])  # m, world frame
CAMERA_TARGET = np.array([0.4, 0.0, 0.3])  # m
MAX_REPLAY_BYTES = 10 * 1024 * 1024


def SetDefaultCamera(meshcat):
    """Points Meshcat's camera at the workspace."""
    meshcat.SetCameraPose(CAMERA_POSITION, CAMERA_TARGET)


def StartMeshcatWithCamera():
    """Starts Meshcat (``pydrake.geometry.StartMeshcat``), points its camera
    at the workspace (``SetDefaultCamera``) and prints its URL to stdout
    (``Meshcat: <url>``, flushed); returns the Meshcat. The ``--meshcat``
    option of the commands."""
    from pydrake.geometry import StartMeshcat

    meshcat = StartMeshcat()
    SetDefaultCamera(meshcat)
    print(f"Meshcat: {meshcat.web_url()}", flush=True)
    return meshcat


def WriteReplayHtml(meshcat, path, *, max_bytes: int = MAX_REPLAY_BYTES
                    ) -> pathlib.Path:
    """Writes ``meshcat``'s scene and published recording to ``path`` as a
    self-contained HTML page (atomically). Raises ValueError when the page
    would exceed ``max_bytes`` (record at a lower rate or shorter)."""
    html = meshcat.StaticHtml()
    size = len(html.encode())
    if size > max_bytes:
        raise ValueError(
            f"replay: the page would be {size / 1e6:.1f} MB, more than "
            f"{max_bytes / 1e6:.1f} MB; publish the recording at a lower "
            "rate or record less")
    with atomic_output(path) as tmp:
        tmp.write_text(html)
    return pathlib.Path(path)
