"""CFL-adaptive substeps: how many equal substeps a frame needs, and how many it gets."""

import math


def substeps_needed(max_speed, dx, frame_dt, cfl, gravity_magnitude=0.0):
    """Smallest number of equal substeps that keeps every particle within the CFL bound.

    max_speed : m/s, the fastest particle at the start of the frame; dx : m;
    frame_dt : s; cfl : the largest number of cells a particle may cross per
    substep; gravity_magnitude : m/s^2. The speed estimate adds what gravity
    can add over the frame, so a falling sheet does not outrun the bound
    mid-frame. Returns at least 1.
    """
    speed = max_speed + gravity_magnitude * frame_dt
    if not speed > 0.0:
        return 1
    return max(1, math.ceil(frame_dt * speed / (cfl * dx)))


def cells_per_substep(max_speed, dx, frame_dt, substeps, gravity_magnitude=0.0):
    """Cells the fastest particle may cross per substep when a frame takes ``substeps``."""
    return frame_dt * (max_speed + gravity_magnitude * frame_dt) / (substeps * dx)
