//! Walks along the boundary loops of a triangulation: domain-side angles and the neighbours one quad away.

use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::TriMesh;

/// Domain-side angle at v between the boundary neighbours `prev` and `next` (domain on the left of prev → v → next).
pub fn domain_angle(pos: &[P2], prev: u32, v: u32, next: u32) -> f64 {
    let c = pos[v as usize];
    let a = geom::sub(pos[next as usize], c);
    let b = geom::sub(pos[prev as usize], c);
    let ang = geom::cross(a, b).atan2(geom::dot(a, b));
    if ang <= 0.0 {
        ang + 2.0 * std::f64::consts::PI
    } else {
        ang
    }
}

/// Per boundary vertex of each loop (domain on the left): the loop neighbours about h away (stopping at corners).
pub fn quad_scale_neighbours(tm: &TriMesh) -> Vec<(u32, u32, u32)> {
    let mut out = Vec::new();
    for (li, l) in tm.loops.iter().enumerate() {
        let mut l = l.clone();
        if tm.loop_reversed.get(li).copied().unwrap_or(false) {
            l.reverse();
        }
        let m = l.len();
        if m < 3 {
            continue;
        }
        for i in 0..m {
            let v = l[i];
            let walk = |dir: isize| -> u32 {
                let mut len = 0.0;
                let mut j = i as isize;
                let mut last = v;
                for _ in 0..m - 1 {
                    j = (j + dir).rem_euclid(m as isize);
                    let w = l[j as usize];
                    len += geom::dist(tm.verts[last as usize], tm.verts[w as usize]);
                    last = w;
                    if len >= tm.h || tm.corner[w as usize] {
                        break;
                    }
                }
                last
            };
            out.push((walk(-1), v, walk(1)));
        }
    }
    out
}
