//! Point clouds for the tests and benches: a box's surface as a depth sensor samples it.

use super::Rng;

/// Points on the surface of a box of full sides `size` centred at the origin, on a grid of
/// about `spacing` on every face, each moved by up to `noise` along every axis (seeded).
pub fn box_surface(size: [f64; 3], spacing: f64, noise: f64, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = Rng::new(seed);
    let mut points = Vec::new();
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let (nu, nv) = (
            (size[u] / spacing).round().max(1.0) as usize,
            (size[v] / spacing).round().max(1.0) as usize,
        );
        for side in [-0.5, 0.5] {
            for i in 0..=nu {
                for j in 0..=nv {
                    let mut p = [0.0; 3];
                    p[axis] = side * size[axis];
                    p[u] = (i as f64 / nu as f64 - 0.5) * size[u];
                    p[v] = (j as f64 / nv as f64 - 0.5) * size[v];
                    for c in &mut p {
                        *c += rng.uniform(-noise, noise);
                    }
                    points.push(p);
                }
            }
        }
    }
    points
}

/// A binary little-endian PLY of `points` (float x, y, z and an unused intensity, as a
/// sensor's driver writes them).
pub fn binary_ply(points: &[[f64; 3]]) -> Vec<u8> {
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by tests/common/cloud.rs\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float intensity\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        for c in p {
            bytes.extend((*c as f32).to_le_bytes());
        }
        bytes.extend(1.0f32.to_le_bytes());
    }
    bytes
}

/// `count` points spread evenly on a sphere of `radius` about `centre` (a Fibonacci
/// lattice), each moved by up to `noise` along every axis (seeded).
pub fn ball_surface(centre: [f64; 3], radius: f64, count: usize, noise: f64, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = Rng::new(seed);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / count as f64;
            let ring = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            let p = [ring * a.cos(), ring * a.sin(), z];
            std::array::from_fn(|k| centre[k] + radius * p[k] + rng.uniform(-noise, noise))
        })
        .collect()
}
