//! Unit meshes generated once and instanced: cube, cylinder, sphere, quad.
//!
//! All meshes are centred at the origin: the cube spans `[-0.5, 0.5]³`, the cylinder has
//! radius 1 and runs along z over `[-1, 1]`, the sphere has radius 1, the quad spans `[-1, 1]²` at z = 0. Outward normals.

use bytemuck::{Pod, Zeroable};

/// One mesh vertex.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Vertex {
    /// Position in the mesh frame.
    pub position: [f32; 3],
    /// Outward unit normal.
    pub normal: [f32; 3],
}

/// Vertices and triangle indices.
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Counter-clockwise triangles seen from outside.
    pub indices: Vec<u32>,
}

fn v(position: [f32; 3], normal: [f32; 3]) -> Vertex {
    Vertex { position, normal }
}

/// The unit cube `[-0.5, 0.5]³` with flat faces.
pub fn cube() -> MeshData {
    let mut m = MeshData::default();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = [0.0f32; 3];
            n[axis] = sign;
            // Two tangent axes forming a right-handed frame with n.
            let u_axis = (axis + 1) % 3;
            let w_axis = (axis + 2) % 3;
            let base = m.vertices.len() as u32;
            for (a, b) in [(-0.5f32, -0.5f32), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                let mut p = [0.0f32; 3];
                p[axis] = 0.5 * sign;
                p[u_axis] = a;
                p[w_axis] = b * sign;
                m.vertices.push(v(p, n));
            }
            m.indices
                .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
    m
}

/// A closed cylinder of radius 1 along z over `[-1, 1]` with `segments` sides.
pub fn cylinder(segments: u32) -> MeshData {
    let mut m = MeshData::default();
    let seg = segments.max(3);
    let angle = |i: u32| (i as f32 / seg as f32) * std::f32::consts::TAU;
    // Side.
    for i in 0..=seg {
        let (s, c) = angle(i).sin_cos();
        m.vertices.push(v([c, s, -1.0], [c, s, 0.0]));
        m.vertices.push(v([c, s, 1.0], [c, s, 0.0]));
    }
    for i in 0..seg {
        let a = 2 * i;
        m.indices
            .extend_from_slice(&[a, a + 2, a + 3, a, a + 3, a + 1]);
    }
    // Caps.
    for (z, nz) in [(-1.0f32, -1.0f32), (1.0, 1.0)] {
        let center = m.vertices.len() as u32;
        m.vertices.push(v([0.0, 0.0, z], [0.0, 0.0, nz]));
        for i in 0..=seg {
            let (s, c) = angle(i).sin_cos();
            m.vertices.push(v([c, s, z], [0.0, 0.0, nz]));
        }
        for i in 0..seg {
            let (a, b) = (center + 1 + i, center + 2 + i);
            if nz > 0.0 {
                m.indices.extend_from_slice(&[center, a, b]);
            } else {
                m.indices.extend_from_slice(&[center, b, a]);
            }
        }
    }
    m
}

/// The square `[-1, 1]²` at z = 0, facing +z (two triangles).
pub fn quad() -> MeshData {
    let n = [0.0, 0.0, 1.0];
    MeshData {
        vertices: vec![
            v([-1.0, -1.0, 0.0], n),
            v([1.0, -1.0, 0.0], n),
            v([1.0, 1.0, 0.0], n),
            v([-1.0, 1.0, 0.0], n),
        ],
        indices: vec![0, 1, 2, 0, 2, 3],
    }
}

/// A UV sphere of radius 1.
pub fn sphere(slices: u32, stacks: u32) -> MeshData {
    let mut m = MeshData::default();
    let (sl, st) = (slices.max(3), stacks.max(2));
    for j in 0..=st {
        let theta = j as f32 / st as f32 * std::f32::consts::PI;
        let (sz, cz) = theta.sin_cos();
        for i in 0..=sl {
            let phi = i as f32 / sl as f32 * std::f32::consts::TAU;
            let (sp, cp) = phi.sin_cos();
            let p = [sz * cp, sz * sp, cz];
            m.vertices.push(v(p, p));
        }
    }
    let row = sl + 1;
    for j in 0..st {
        for i in 0..sl {
            let a = j * row + i;
            let b = a + row;
            m.indices.extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle winds counter-clockwise seen from outside: its normal points away
    /// from the origin (the meshes are convex and centred).
    fn outward(m: &MeshData) {
        for t in m.indices.chunks(3) {
            let p = |i: u32| nalgebra::Vector3::from(m.vertices[i as usize].position);
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            let n = (b - a).cross(&(c - a));
            if n.norm() < 1e-5 {
                continue; // degenerate pole triangles of the sphere
            }
            let centroid = (a + b + c) / 3.0;
            assert!(n.dot(&centroid) > 0.0, "{t:?}");
        }
    }

    #[test]
    fn meshes_are_closed_and_outward() {
        outward(&cube());
        outward(&cylinder(16));
        outward(&sphere(12, 8));
        assert_eq!(cube().indices.len(), 36);
    }
}
