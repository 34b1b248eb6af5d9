"""3-vectors as tuples of floats, for the few products per call of the per-step geometry, where
numpy's per-call cost on arrays of three would dominate."""


def cross(a, b):
    """a × b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
