"""Contacts carry the normal of the surface that was touched: the teaching
controller logs the nearest surface's normal n (world = FR3 base frame) at
every sample, exact for a hyperplane and for a surface read from the scene,
where the normal estimated from the contact force leans by up to atan(μ)
while the tool slides. The TOPP's contact-approach constraint (eq. 15) then
limits the approach speed along that normal.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def surface_normals_from_teaching(teaching, root_context
                                  ) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,) s, n (N, 3)): the normal of the nearest surface logged by a
    ``teach.TeachingDiagram`` after simulating it in ``root_context``
    (rows of NaN where no surface was known)."""
    from kinteach_drake.teach import DIAGNOSTICS

    loggers = getattr(teaching, "loggers", None)
    if not isinstance(loggers, dict) or "diagnostics" not in loggers:
        raise ValueError(
            "teaching: expected a TeachingDiagram (with the logger "
            f"'diagnostics'), got {type(teaching).__name__}")
    log = loggers["diagnostics"].FindLog(root_context)
    rows = [DIAGNOSTICS.index(name) for name in ("n_x", "n_y", "n_z")]
    return log.sample_times().copy(), log.data()[rows].T.copy()


def with_surface_normals(contacts, t, normals, *, max_offset: float = 0.01
                         ) -> tuple:
    """``contacts`` (ContactTransitions) with each normal replaced by the
    logged surface normal at the sample of ``t`` (s) nearest to the
    contact's time; a contact with no finite normal within ``max_offset``
    (s) of it keeps its own (e.g. the one estimated from the force)."""
    t = np.asarray(t, dtype=float)
    normals = np.asarray(normals, dtype=float)
    if t.ndim != 1 or normals.shape != (t.size, 3) or t.size == 0:
        raise ValueError(
            "normals: expected one unit 3-vector per sample time (N, 3), "
            f"got {normals.shape} for {t.shape} times")
    out = []
    for contact in contacts:
        k = int(np.clip(np.searchsorted(t, contact.time), 0, t.size - 1))
        if k > 0 and abs(t[k - 1] - contact.time) < abs(t[k] - contact.time):
            k -= 1
        n = normals[k]
        if abs(t[k] - contact.time) <= max_offset and np.all(np.isfinite(n)):
            contact = dataclasses.replace(contact, normal=n)
        out.append(contact)
    return tuple(out)
