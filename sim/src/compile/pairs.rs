//! The geom pairs that may collide, as MuJoCo's compiler and collision filter decide them
//! (contype/conaffinity, no parent-child pairs, no pairs within one welded body), with their
//! contact parameters mixed as MuJoCo mixes them (priority, else max friction and condim and
//! solmix-weighted solref/solimp).

use crate::model::{GeomPair, Model, Shape, NONE};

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
pub(crate) fn candidate_pairs(m: &Model) -> Vec<GeomPair> {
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
    // MuJoCo's contact order (mj_collision): body pairs by signature (lower body id first); within
    // a body pair, by the contact's geoms (the lower-typed first, as the pair stores them), as
    // its midphase sorts them. The order reaches PGS, whose sweep order is a fixed permutation of
    // the rows (Humanoid's).
    let key = |p: &GeomPair| {
        let (b1, b2) = (m.geoms[p.g1].body, m.geoms[p.g2].body);
        (b1.min(b2), b1.max(b2), p.g1, p.g2)
    };
    pairs.sort_by_key(key);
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
