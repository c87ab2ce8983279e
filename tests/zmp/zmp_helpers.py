"""Support polygons for the ZMP walker's tests: the soles' rectangles from the facts table."""

from __future__ import annotations

import math

from darwind.robot.facts import SOLE

Point = tuple[float, float]


def sole_corners(x: float, y: float, yaw_deg: float, leg: int) -> list[Point]:
    """The four corners of a sole on the floor, for a foothold (ankle point, heading) of leg
    0 (left) or 1 (right): facts.SOLE is the left sole in the ankle frame, mirrored on the right."""
    (sx, sy, _), (cx, cy, _) = SOLE.size, SOLE.centre
    cy = cy if leg == 0 else -cy
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    corners = []
    for dx, dy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        px, py = cx + dx * sx / 2, cy + dy * sy / 2
        corners.append((x + c * px - s * py, y + s * px + c * py))
    return corners


def hull(points: list[Point]) -> list[Point]:
    """Convex hull, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(points))

    def cross(o: Point, a: Point, b: Point) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Point] = []
    upper: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def margin(point: Point, polygon: list[Point]) -> float:
    """Signed distance from point to a counter-clockwise convex polygon's edges: > 0 inside."""
    worst = math.inf
    for (ax, ay), (bx, by) in zip(polygon, polygon[1:] + polygon[:1]):
        ex, ey = bx - ax, by - ay
        worst = min(worst, (ex * (point[1] - ay) - ey * (point[0] - ax)) / math.hypot(ex, ey))
    return worst


def support_polygon(out) -> list[Point]:
    """The support polygon of a ZmpStep: the stance sole in single support, else both soles'."""
    feet = [sole_corners(f[0], f[1], f[3], leg) for leg, f in enumerate(out.feet)]
    if out.support == "L":
        return hull(feet[0])
    if out.support == "R":
        return hull(feet[1])
    return hull(feet[0] + feet[1])
