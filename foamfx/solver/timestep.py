"""CFL-adaptive substeps: how many equal substeps a frame needs."""

import math


def substep_count(max_speed, dx, frame_dt, cfl, min_substeps, max_substeps, gravity_magnitude=0.0):
    """Number of equal substeps for the next frame.

    The speed estimate adds what gravity can add over the frame, so a falling
    sheet does not outrun the CFL bound mid-frame. ``cfl`` is the largest
    number of cells a particle may cross per substep.
    """
    speed = max_speed + gravity_magnitude * frame_dt
    if speed <= 0.0:
        return min_substeps
    n = math.ceil(frame_dt * speed / (cfl * dx))
    return int(min(max(n, min_substeps), max_substeps))
