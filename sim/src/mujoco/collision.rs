//! Contact detection with MuJoCo's rules: which geom pairs may touch (contype/conaffinity, no
//! parent-child pairs, no pairs within one welded body), how pair parameters mix, and MuJoCo's
//! primitive colliders for the shapes these robots use, including how many contacts each makes
//! (a capsule on a plane gives one per end sphere, a box on a plane up to four corners). Contacts
//! are kept when their distance is below the pair's margin.

use crate::data::{Contact, Data};
use crate::model::{GeomPair, JointKind, Model, Shape, NONE};
use nalgebra::{Matrix3, Vector3};

const MINVAL: f64 = 1e-15;

fn shape_rank(s: &Shape) -> u8 {
    // MuJoCo's mjtGeom order: plane 0, sphere 2, capsule 3, box 6.
    match s {
        Shape::Plane => 0,
        Shape::Sphere { .. } => 2,
        Shape::Capsule { .. } => 3,
        Shape::Box { .. } => 6,
    }
}

/// MuJoCo's weld id: the body itself if a joint connects it to its parent, else its parent's weld.
fn weld_ids(m: &Model) -> Vec<usize> {
    let mut weld = vec![0; m.bodies.len()];
    for b in 1..m.bodies.len() {
        let mut has_joint = false;
        let mut l = m.bodies[b].link;
        while l != 0 && m.links[l].body == b {
            if m.links[l].joint != NONE {
                has_joint = true;
            }
            l = m.links[l].parent;
        }
        weld[b] = if has_joint { b } else { weld[m.bodies[b].parent] };
    }
    weld
}

/// All geom pairs that can collide, with their mixed contact parameters.
pub fn candidate_pairs(m: &Model) -> Vec<GeomPair> {
    let weld = weld_ids(m);
    let weld_parent = |w: usize| if w == 0 { 0 } else { weld[m.bodies[w].parent] };
    let mut pairs = Vec::new();
    for a in 0..m.geoms.len() {
        for b in a + 1..m.geoms.len() {
            let (ga, gb) = (&m.geoms[a], &m.geoms[b]);
            if (ga.contype & gb.conaffinity) == 0 && (gb.contype & ga.conaffinity) == 0 {
                continue;
            }
            let (wa, wb) = (weld[ga.body], weld[gb.body]);
            if wa == wb {
                continue;
            }
            if wa != 0 && wb != 0 && (wa == weld_parent(wb) || wb == weld_parent(wa)) {
                continue;
            }
            let (g1, g2) = if shape_rank(&ga.shape) <= shape_rank(&gb.shape) { (a, b) } else { (b, a) };
            pairs.push(mix(m, g1, g2));
        }
    }
    pairs
}

fn mix(m: &Model, g1: usize, g2: usize) -> GeomPair {
    let (a, b) = (&m.geoms[g1], &m.geoms[g2]);
    let (condim, f, solref, solimp);
    if a.priority != b.priority {
        let w = if a.priority > b.priority { a } else { b };
        condim = w.condim;
        f = w.friction;
        solref = w.solref;
        solimp = w.solimp;
    } else {
        condim = a.condim.max(b.condim);
        f = [a.friction[0].max(b.friction[0]), a.friction[1].max(b.friction[1]), a.friction[2].max(b.friction[2])];
        let (s1, s2) = (a.solmix, b.solmix);
        let w = if s1 < MINVAL && s2 < MINVAL {
            0.5
        } else if s1 < MINVAL {
            0.0
        } else if s2 < MINVAL {
            1.0
        } else {
            s1 / (s1 + s2)
        };
        solref = if a.solref[0] > 0.0 && b.solref[0] > 0.0 {
            [w * a.solref[0] + (1.0 - w) * b.solref[0], w * a.solref[1] + (1.0 - w) * b.solref[1]]
        } else {
            [a.solref[0].min(b.solref[0]), a.solref[1].min(b.solref[1])]
        };
        let mut si = [0.0; 5];
        for i in 0..5 {
            si[i] = w * a.solimp[i] + (1.0 - w) * b.solimp[i];
        }
        solimp = si;
    }
    let friction = [f[0], f[0], f[1], f[2], f[2]].map(|x: f64| x.max(1e-5));
    GeomPair { g1, g2, condim, friction, margin: a.margin + b.margin, gap: a.gap + b.gap, solref, solimp }
}

/// MuJoCo's mju_makeFrame: rows normal, tangent, normal x tangent.
pub fn make_frame(n: &Vector3<f64>, tangent: &Vector3<f64>) -> Matrix3<f64> {
    let n = n.normalize();
    let mut y = *tangent;
    if y.norm_squared() < 0.25 {
        y = if n.y.abs() < 0.5 { Vector3::y() } else { Vector3::z() };
    }
    y -= n * n.dot(&y);
    let ny = y.norm();
    y = if ny < MINVAL { Vector3::x() } else { y / ny };
    let z = n.cross(&y);
    Matrix3::from_rows(&[n.transpose(), y.transpose(), z.transpose()])
}

/// Radius of the sphere around a geom's centre that contains it (MuJoCo's geom_rbound); planes
/// are unbounded.
pub fn bound_radius(s: &Shape) -> f64 {
    match *s {
        Shape::Plane => f64::INFINITY,
        Shape::Sphere { radius } => radius,
        Shape::Capsule { radius, half_length } => radius + half_length,
        Shape::Box { half } => (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt(),
    }
}

/// Find all contacts of the current pose into `d.contacts`.
pub fn detect(m: &Model, d: &mut Data) {
    d.contacts.clear();
    for (pi, p) in m.pairs.iter().enumerate() {
        let margin = p.margin;
        let (g1, g2) = (p.g1, p.g2);
        let (s1, s2) = (m.geoms[g1].shape, m.geoms[g2].shape);
        let (p1, r1) = (d.geom_xpos[g1], d.geom_xmat[g1]);
        let (p2, r2) = (d.geom_xpos[g2], d.geom_xmat[g2]);
        // Bounding-sphere test first (exact colliders below only report dist < margin anyway).
        let rb2 = m.geoms[g2].rbound;
        if s1 == Shape::Plane {
            if (p2 - p1).dot(&r1.column(2)) > rb2 + margin {
                continue;
            }
        } else if (p2 - p1).norm_squared() > (m.geoms[g1].rbound + rb2 + margin).powi(2) {
            continue;
        }
        let mut push = |dist: f64, pos: Vector3<f64>, normal: Vector3<f64>, tangent: Vector3<f64>| {
            if dist < margin {
                d.contacts.push(Contact {
                    pair: pi,
                    g1,
                    g2,
                    dist,
                    pos,
                    frame: make_frame(&normal, &tangent),
                    includemargin: margin - p.gap,
                    efc_adr: 0,
                    dim: p.condim,
                });
            }
        };
        match (s1, s2) {
            (Shape::Plane, Shape::Sphere { radius }) => {
                let n = r1.column(2).into_owned();
                if let Some((dist, pos)) = plane_sphere(&p1, &n, &p2, radius, margin) {
                    push(dist, pos, n, Vector3::zeros());
                }
            }
            (Shape::Plane, Shape::Capsule { radius, half_length }) => {
                let n = r1.column(2).into_owned();
                let axis = r2.column(2).into_owned();
                for s in [1.0, -1.0] {
                    let c = p2 + axis * (s * half_length);
                    if let Some((dist, pos)) = plane_sphere(&p1, &n, &c, radius, margin) {
                        push(dist, pos, n, axis);
                    }
                }
            }
            (Shape::Plane, Shape::Box { half }) => {
                let n = r1.column(2).into_owned();
                let c = (p2 - p1).dot(&n);
                let mut found = 0;
                for i in 0..8 {
                    let sx = if i & 1 != 0 { half[0] } else { -half[0] };
                    let sy = if i & 2 != 0 { half[1] } else { -half[1] };
                    let sz = if i & 4 != 0 { half[2] } else { -half[2] };
                    let corner = r2 * Vector3::new(sx, sy, sz);
                    let ld = n.dot(&corner);
                    if c + ld > margin || ld > 0.0 {
                        continue;
                    }
                    let dist = c + ld;
                    push(dist, p2 + corner - n * (dist / 2.0), n, Vector3::zeros());
                    found += 1;
                    if found >= 4 {
                        break;
                    }
                }
            }
            (Shape::Sphere { radius: ra }, Shape::Sphere { radius: rb }) => {
                if let Some((dist, pos, n)) = sphere_sphere(&p1, ra, &p2, rb, margin) {
                    push(dist, pos, n, Vector3::zeros());
                }
            }
            (Shape::Sphere { radius: ra }, Shape::Capsule { radius: rb, half_length }) => {
                let axis = r2.column(2).into_owned();
                let t = (p1 - p2).dot(&axis).clamp(-half_length, half_length);
                let q = p2 + axis * t;
                if let Some((dist, pos, n)) = sphere_sphere(&p1, ra, &q, rb, margin) {
                    push(dist, pos, n, Vector3::zeros());
                }
            }
            (Shape::Capsule { radius: ra, half_length: ha }, Shape::Capsule { radius: rb, half_length: hb }) => {
                let (aa, ab) = (r1.column(2).into_owned(), r2.column(2).into_owned());
                let (ca, cb) = segment_closest(&p1, &aa, ha, &p2, &ab, hb);
                if let Some((dist, pos, n)) = sphere_sphere(&ca, ra, &cb, rb, margin) {
                    push(dist, pos, n, Vector3::zeros());
                }
            }
            _ => {}
        }
    }
}

fn plane_sphere(
    pp: &Vector3<f64>,
    n: &Vector3<f64>,
    c: &Vector3<f64>,
    r: f64,
    margin: f64,
) -> Option<(f64, Vector3<f64>)> {
    let h = (c - pp).dot(n);
    if h > margin + r {
        return None;
    }
    let dist = h - r;
    Some((dist, c - n * (dist / 2.0 + r)))
}

fn sphere_sphere(
    c1: &Vector3<f64>,
    r1: f64,
    c2: &Vector3<f64>,
    r2: f64,
    margin: f64,
) -> Option<(f64, Vector3<f64>, Vector3<f64>)> {
    let dv = c2 - c1;
    let len = dv.norm();
    let dist = len - r1 - r2;
    if dist > margin {
        return None;
    }
    let n = if len < MINVAL { Vector3::x() } else { dv / len };
    Some((dist, c1 + n * (r1 + dist / 2.0), n))
}

/// Closest points of two segments (centre, unit axis, half length).
fn segment_closest(
    pa: &Vector3<f64>,
    aa: &Vector3<f64>,
    ha: f64,
    pb: &Vector3<f64>,
    ab: &Vector3<f64>,
    hb: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let r = pa - pb;
    let b = aa.dot(ab);
    let (c, f) = (aa.dot(&r), ab.dot(&r));
    let denom = 1.0 - b * b;
    let mut s = if denom > 1e-12 { ((b * f - c) / denom).clamp(-ha, ha) } else { 0.0 };
    let mut t = (b * s + f).clamp(-hb, hb);
    s = (b * t - c).clamp(-ha, ha);
    t = (b * s + f).clamp(-hb, hb);
    (pa + aa * s, pb + ab * t)
}

/// Does the model have a free joint (a floating base)?
pub fn has_free_joint(m: &Model) -> bool {
    m.joints.iter().any(|j| j.kind == JointKind::Free)
}
