//! Point-to-skin queries: parry's BVH for a cold start, then closest-feature
//! tracking on the mesh for the following steps.
//!
//! A face sample moves a few micrometres per 2 ms servo step, so its nearest
//! skin triangle is almost always the previous one or a neighbour. Walking
//! the mesh from the previous triangle (closest-feature tracking, M. C. Lin
//! and J. F. Canny, "A fast algorithm for incremental distance calculation",
//! ICRA 1991) costs a few triangle tests instead of a BVH descent that, for a
//! point `d` below a finely meshed skin, must visit every triangle within a
//! horizontal radius `d` (hundreds at 1 cm). The walk stops on the first
//! triangle whose foot of the perpendicular lies inside it. Under a convex
//! skin a neighbouring facet may hold a slightly nearer foot (the walk lags
//! by up to one facet), so the depth can exceed the exact mesh distance by
//! about `depth * (h / R)^2` (2 um at 2 cm depth for a 1.5 mm mesh on a
//! 15 cm radius) and the normal can lag by about `depth * h / R^2` (1.3e-3
//! rad there): both far below the force noise and the mesh's own error. The walk needs the skin not to
//! fold back within the penetration depth, which holds for skin (radii of
//! curvature of many centimetres).

use nalgebra::{Point3, Vector3};
use rapier3d::parry::query::PointQueryWithLocation;
use rapier3d::parry::shape::TriMesh;

use super::skin::SkinSurface;

/// No triangle cached.
pub(crate) const NO_TRIANGLE: u32 = u32::MAX;

/// Longest walk before falling back to the BVH (a jump of many triangles).
const MAX_WALK: usize = 64;

/// Which feature of a triangle the closest point lies on.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Feature {
    /// Vertex 0, 1 or 2 of the triangle.
    Vertex(u8),
    /// Edge 0 (v0 v1), 1 (v1 v2) or 2 (v2 v0).
    Edge(u8),
    /// The interior.
    Face,
}

/// Closest point of a triangle to a query point.
#[derive(Clone, Copy, Debug)]
struct Closest {
    point: Point3<f64>,
    bary: [f64; 3],
    feature: Feature,
    dist2: f64,
}

/// Closest point on triangle `abc` to `p` (C. Ericson, *Real-Time Collision
/// Detection*, 2005, sec. 5.1.5), with barycentric coordinates and feature.
fn closest_on_triangle(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> Closest {
    let make = |bary: [f64; 3], feature| {
        let point = Point3::from(a.coords * bary[0] + b.coords * bary[1] + c.coords * bary[2]);
        Closest {
            point,
            bary,
            feature,
            dist2: (point - p).norm_squared(),
        }
    };
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return make([1.0, 0.0, 0.0], Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return make([0.0, 1.0, 0.0], Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return make([1.0 - v, v, 0.0], Feature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return make([0.0, 0.0, 1.0], Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return make([1.0 - w, 0.0, w], Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return make([0.0, 1.0 - w, w], Feature::Edge(1));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    make([1.0 - v - w, v, w], Feature::Face)
}

/// One skin triangle with its face normal and smoothed vertex normals.
#[derive(Clone, Copy, Debug)]
struct Triangle {
    v: [Point3<f64>; 3],
    normal: Vector3<f64>,
    vertex_normals: [Vector3<f64>; 3],
}

/// The skin in f64 with adjacency and smoothed vertex normals, beside parry's f32 mesh.
///
/// Depth and normal are evaluated in f64 on the original vertices, so the
/// f32 mesh costs no precision, and the normal is interpolated across
/// triangles (Phong) so a probe sliding over a faceted skin feels no
/// facet-to-facet jumps in force direction.
#[derive(Clone, Debug)]
pub(crate) struct SkinGeometry {
    /// Everything a query reads about a triangle, packed together so that a
    /// query touches two cache lines instead of eight scattered ones.
    triangles: Vec<Triangle>,
    indices: Vec<[u32; 3]>,
    /// Triangle across edge 0, 1, 2 of each triangle, or `NO_TRIANGLE` at the border.
    neighbours: Vec<[u32; 3]>,
    /// Triangles around each vertex: `vertex_triangles[vertex_start[v]..vertex_start[v + 1]]`.
    vertex_start: Vec<u32>,
    vertex_triangles: Vec<u32>,
}

impl SkinGeometry {
    /// Precomputes normals and adjacency of `skin`.
    pub(crate) fn new(skin: &SkinSurface) -> Self {
        let vertices = skin.vertices().to_vec();
        let indices = skin.indices().to_vec();
        let mut vertex_normals = vec![Vector3::zeros(); vertices.len()];
        let mut face_normals = Vec::with_capacity(indices.len());
        let mut degree = vec![0u32; vertices.len() + 1];
        for tri in &indices {
            let [a, b, c] = tri.map(|k| vertices[k as usize]);
            // Area-weighted: the unnormalised cross product is twice the area.
            let n = (b - a).cross(&(c - a));
            face_normals.push(n.normalize());
            for &k in tri {
                vertex_normals[k as usize] += n;
                degree[k as usize + 1] += 1;
            }
        }
        for n in &mut vertex_normals {
            *n = n.try_normalize(0.0).unwrap_or_else(Vector3::z);
        }
        for v in 1..degree.len() {
            degree[v] += degree[v - 1];
        }
        let vertex_start = degree;
        let mut fill = vertex_start.clone();
        let mut vertex_triangles = vec![0u32; indices.len() * 3];
        for (t, tri) in indices.iter().enumerate() {
            for &k in tri {
                vertex_triangles[fill[k as usize] as usize] = t as u32;
                fill[k as usize] += 1;
            }
        }
        let mut edges: std::collections::HashMap<(u32, u32), (u32, u8)> =
            std::collections::HashMap::with_capacity(indices.len() * 2);
        let mut neighbours = vec![[NO_TRIANGLE; 3]; indices.len()];
        for (t, tri) in indices.iter().enumerate() {
            for e in 0..3u8 {
                let (i, j) = (tri[e as usize], tri[(e as usize + 1) % 3]);
                let key = (i.min(j), i.max(j));
                if let Some(&(other, oe)) = edges.get(&key) {
                    neighbours[t][e as usize] = other;
                    neighbours[other as usize][oe as usize] = t as u32;
                } else {
                    edges.insert(key, (t as u32, e));
                }
            }
        }
        let triangles = indices
            .iter()
            .zip(&face_normals)
            .map(|(tri, n)| Triangle {
                v: tri.map(|k| vertices[k as usize]),
                normal: *n,
                vertex_normals: tri.map(|k| vertex_normals[k as usize]),
            })
            .collect();
        Self {
            triangles,
            indices,
            neighbours,
            vertex_start,
            vertex_triangles,
        }
    }

    fn closest(&self, p: &Point3<f64>, t: u32) -> Closest {
        let [a, b, c] = &self.triangles[t as usize].v;
        closest_on_triangle(p, a, b, c)
    }

    /// Walks from triangle `t` to neighbours while they are strictly closer;
    /// `None` when the walk gets too long (fall back to the BVH).
    fn walk(&self, p: &Point3<f64>, mut t: u32) -> Option<(u32, Closest)> {
        let mut best = self.closest(p, t);
        for _ in 0..MAX_WALK {
            let mut next = None;
            let consider = |cand: u32, next: &mut Option<(u32, Closest)>| {
                if cand == NO_TRIANGLE || cand == t {
                    return;
                }
                let c = self.closest(p, cand);
                let bound = next
                    .as_ref()
                    .map_or(best.dist2, |n: &(u32, Closest)| n.1.dist2);
                if c.dist2 < bound {
                    *next = Some((cand, c));
                }
            };
            match best.feature {
                Feature::Face => return Some((t, best)),
                Feature::Edge(e) => consider(self.neighbours[t as usize][e as usize], &mut next),
                Feature::Vertex(k) => {
                    let v = self.indices[t as usize][k as usize] as usize;
                    let range = self.vertex_start[v] as usize..self.vertex_start[v + 1] as usize;
                    for &cand in &self.vertex_triangles[range] {
                        consider(cand, &mut next);
                    }
                }
            }
            match next {
                Some((cand, c)) => {
                    t = cand;
                    best = c;
                }
                // No neighbour is closer: a ridge, a vertex or the border.
                None => return Some((t, best)),
            }
        }
        None
    }

    /// Signed distance of `p` to the skin (positive inside the tissue), the
    /// outward unit normal there and the nearest triangle; starts from the
    /// triangle `hint` when there is one, else asks parry's BVH (bounded by
    /// `max_dist`; `None` when the skin is further than that).
    #[inline]
    pub(crate) fn penetration(
        &self,
        mesh: &TriMesh,
        p: &Point3<f64>,
        hint: u32,
        max_dist: f32,
    ) -> Option<(f64, Vector3<f64>, u32)> {
        let found = if hint != NO_TRIANGLE && (hint as usize) < self.indices.len() {
            self.walk(p, hint)
        } else {
            None
        };
        let (tri, closest) = match found {
            Some(f) => f,
            None => {
                let pf = rapier3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32);
                let (_, (tri, _)) =
                    mesh.project_local_point_and_get_location_with_max_dist(pf, false, max_dist)?;
                // parry's f32 answer seeds the f64 walk, which polishes it.
                self.walk(p, tri)
                    .unwrap_or_else(|| (tri, self.closest(p, tri)))
            }
        };
        let data = &self.triangles[tri as usize];
        let face_normal = data.normal;
        let depth = match closest.feature {
            // Nearest point inside the face: the distance to its plane.
            Feature::Face => (data.v[0] - p).dot(&face_normal),
            // On an edge or vertex: the distance to it, inside when behind
            // the face's outward normal.
            _ => {
                let to_surface = closest.point - p;
                let dist = closest.dist2.sqrt();
                if to_surface.dot(&face_normal) > 0.0 {
                    dist
                } else {
                    -dist
                }
            }
        };
        let w = closest.bary;
        let n = data.vertex_normals[0] * w[0]
            + data.vertex_normals[1] * w[1]
            + data.vertex_normals[2] * w[2];
        Some((depth, n.try_normalize(1e-12).unwrap_or(face_normal), tri))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_covers_every_voronoi_region() {
        let a = Point3::new(0.0, 0.0, 0.0);
        let b = Point3::new(1.0, 0.0, 0.0);
        let c = Point3::new(0.0, 1.0, 0.0);
        let cases = [
            (
                Point3::new(0.2, 0.2, 0.5),
                Feature::Face,
                Point3::new(0.2, 0.2, 0.0),
            ),
            (Point3::new(-1.0, -1.0, 0.3), Feature::Vertex(0), a),
            (Point3::new(2.0, -0.1, 0.0), Feature::Vertex(1), b),
            (Point3::new(-0.1, 2.0, 0.0), Feature::Vertex(2), c),
            (
                Point3::new(0.5, -1.0, 0.0),
                Feature::Edge(0),
                Point3::new(0.5, 0.0, 0.0),
            ),
            (
                Point3::new(1.0, 1.0, 0.0),
                Feature::Edge(1),
                Point3::new(0.5, 0.5, 0.0),
            ),
            (
                Point3::new(-1.0, 0.5, 0.0),
                Feature::Edge(2),
                Point3::new(0.0, 0.5, 0.0),
            ),
        ];
        for (p, feature, expected) in cases {
            let got = closest_on_triangle(&p, &a, &b, &c);
            assert_eq!(got.feature, feature, "{p:?}");
            assert!(
                (got.point - expected).norm() < 1e-12,
                "{p:?}: {:?}",
                got.point
            );
            assert!((got.bary.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn walk_agrees_with_the_bvh_on_a_curved_skin() {
        let r = 0.15;
        let skin = SkinSurface::from_height_fn((-0.1, 0.1), (-0.1, 0.1), 60, 60, |x, y| {
            (r * r - y * y).sqrt() + 0.05 * x * x
        })
        .unwrap();
        let g = SkinGeometry::new(&skin);
        let verts = skin
            .vertices()
            .iter()
            .map(|v| rapier3d::math::Vector::new(v.x as f32, v.y as f32, v.z as f32))
            .collect();
        let mesh = TriMesh::new(verts, skin.indices().to_vec()).unwrap();
        let mut hint = NO_TRIANGLE;
        let mut worst = 0.0f64;
        for k in 0..400 {
            let t = k as f64 * 0.01;
            let p = Point3::new(
                0.06 * t.sin(),
                0.07 * (0.7 * t).cos(),
                r - 0.02 + 0.03 * (1.3 * t).sin(),
            );
            let warm = g.penetration(&mesh, &p, hint, f32::MAX).unwrap();
            let cold = g.penetration(&mesh, &p, NO_TRIANGLE, f32::MAX).unwrap();
            // Under a convex skin two neighbouring facets can each hold the
            // foot of the perpendicular; the walk keeps the one it is on, so
            // the answers may differ by about depth * (h / R)^2 =
            // 40 mm * (3.4 mm / 0.15 m)^2 = 21 um at worst here.
            assert!(
                (warm.0 - cold.0).abs() < 2.5e-5,
                "step {k}: {} vs {}",
                warm.0,
                cold.0
            );
            // Smoothed normals differ by the feet's separation over R:
            // depth * facet angle / R = 40 mm * 0.023 / 0.15 m = 6e-3 at most.
            assert!(
                (warm.1 - cold.1).norm() < 7e-3,
                "step {k}: {:?} vs {:?}",
                warm.1,
                cold.1
            );
            worst = worst.max((warm.0 - cold.0).abs());
            hint = warm.2;
        }
        assert!(worst < 2.5e-5, "{worst}");
    }
}
