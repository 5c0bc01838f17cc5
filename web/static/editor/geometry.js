// Polygon geometry for the editor, the same rules as labeling/geometry.py: the long side of the minimum-area
// rotated rectangle, its angle from the image horizontal, counter-clockwise on screen, wrapped to [-90, 90).

export function convexHull(points) {
  const pts = [...points].sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  if (pts.length < 3) return pts;
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [];
  for (const p of pts) {
    while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], p) <= 0) lower.pop();
    lower.push(p);
  }
  const upper = [];
  for (let i = pts.length - 1; i >= 0; i--) {
    const p = pts[i];
    while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], p) <= 0) upper.pop();
    upper.push(p);
  }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}

export const wrapAngle = (deg) => ((((deg + 90) % 180) + 180) % 180) - 90;

export function rotatedRect(parts, nearSquareRatio = 1.2) {
  const hull = convexHull(parts.flat());
  if (hull.length < 3) return null;
  let best = null;
  for (let i = 0; i < hull.length; i++) {
    const a = hull[i], b = hull[(i + 1) % hull.length];
    const len = Math.hypot(b[0] - a[0], b[1] - a[1]);
    if (len === 0) continue;
    const ux = (b[0] - a[0]) / len, uy = (b[1] - a[1]) / len, vx = -uy, vy = ux;
    let minU = Infinity, maxU = -Infinity, minV = Infinity, maxV = -Infinity;
    for (const p of hull) {
      const pu = p[0] * ux + p[1] * uy, pv = p[0] * vx + p[1] * vy;
      if (pu < minU) minU = pu; if (pu > maxU) maxU = pu;
      if (pv < minV) minV = pv; if (pv > maxV) maxV = pv;
    }
    const area = (maxU - minU) * (maxV - minV);
    if (!best || area < best.area) best = { area, ux, uy, vx, vy, minU, maxU, minV, maxV };
  }
  const eu = best.maxU - best.minU, ev = best.maxV - best.minV;
  const [lx, ly] = eu >= ev ? [best.ux, best.uy] : [best.vx, best.vy];
  const corners = [
    [best.minU, best.minV], [best.maxU, best.minV], [best.maxU, best.maxV], [best.minU, best.maxV],
  ].map(([u, v]) => [u * best.ux + v * best.vx, u * best.uy + v * best.vy]);
  const long = Math.max(eu, ev), short = Math.min(eu, ev);
  return {
    corners,
    angle: wrapAngle((Math.atan2(-ly, lx) * 180) / Math.PI),
    nearSquare: short <= 0 || long / short < nearSquareRatio,
  };
}

// A direction in degrees wrapped to (-180, 180] (labeling.criteria.wrap_reading).
export function wrapReading(deg) {
  let d = deg % 360;
  if (d <= -180) d += 360;
  else if (d > 180) d -= 360;
  return d;
}

// The brand-name rule of labeling.criteria: the text reads within ±45° of the horizontal (not upside down), and
// at least half of it is visible. `reading` is counter-clockwise from the image's +x axis with y up, degrees.
export function meetsBrandnameCriterion(reading, visibleFraction, criterion) {
  if (Math.abs(wrapReading(reading)) > criterion.max_abs_reading_deg) return false;
  return visibleFraction == null || visibleFraction >= criterion.min_visible_fraction;
}

// A brand name's reading direction is a guess (from the long side) until someone sets or confirms it.
export const readingGuessed = (label) => label.reading_guessed === true || label.reading_deg == null;

export function pathData(parts) {
  let d = "";
  for (const part of parts) {
    d += "M" + part.map((p) => `${p[0]},${p[1]}`).join("L") + "Z";
  }
  return d;
}

export function pointInPolygon(pt, part) {
  let inside = false;
  for (let i = 0, j = part.length - 1; i < part.length; j = i++) {
    const [xi, yi] = part[i], [xj, yj] = part[j];
    if (yi > pt[1] !== yj > pt[1] && pt[0] < ((xj - xi) * (pt[1] - yi)) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}

export function nearestEdge(pt, part) {
  let best = { index: -1, dist: Infinity, point: null };
  for (let i = 0; i < part.length; i++) {
    const a = part[i], b = part[(i + 1) % part.length];
    const dx = b[0] - a[0], dy = b[1] - a[1];
    const t = Math.max(0, Math.min(1, ((pt[0] - a[0]) * dx + (pt[1] - a[1]) * dy) / (dx * dx + dy * dy || 1)));
    const q = [a[0] + t * dx, a[1] + t * dy];
    const dist = Math.hypot(pt[0] - q[0], pt[1] - q[1]);
    if (dist < best.dist) best = { index: i, dist, point: q };
  }
  return best;
}
