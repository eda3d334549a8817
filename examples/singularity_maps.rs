//! The seed's singularity maps: for the P6R at the posture and plane of `scenes/p6r_plane.toml`,
//! det(K N_sa) over (θ3, θ4) and over (θ2, θ6), with the closed-form singular families of
//! Eq. 31 drawn over them, written to `docs/sweep_j3_j4.png` and `docs/sweep_j2_j6.png`.
//! `cargo run --release --no-default-features --example singularity_maps` (the same maps as
//! `assur sweep urdf/p6r.urdf --q 0,0.3,1.2,-1.6,0.1,0.9,0 --plane-angles 1.5707963267948966,0.15
//! --joints j3,j4 --png …`).

#[path = "support/exit.rs"]
mod exit;

use std::path::Path;

use assur::davies::p6r;
use assur::io::plot::{self, Picture, Value};
use assur::sweep::{self, Axis, Spec, curves};

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let robot = assur::io::urdf::load(root.join("urdf/p6r.urdf"), &Default::default())?;
    let dims = p6r::detect(&robot).ok_or("urdf/p6r.urdf is the P6R")?;
    let plane = (std::f64::consts::FRAC_PI_2, 0.15);
    for names in [["j3", "j4"], ["j2", "j6"]] {
        let joints = [robot.joint_id(names[0])?.0, robot.joint_id(names[1])?.0];
        let spec = Spec {
            q: vec![0.0, 0.3, 1.2, -1.6, 0.1, 0.9, 0.0],
            axes: joints.map(|joint| Axis {
                joint,
                range: Axis::default_range(&robot, joint),
                points: 400,
            }),
            plane_angles: plane,
            attach: p6r::elbow(&robot)?,
        };
        let map = sweep::sweep(&robot, &spec)?;
        let curves = curves::p6r_curves(&dims, &spec);
        let title = format!(
            "P6R, seed posture and plane — log10 |det(K N_sa)| over {}, {}",
            names[0], names[1]
        );
        let file = root.join(format!("docs/sweep_{}_{}.png", names[0], names[1]));
        plot::write_png(
            &Picture {
                map: &map,
                axes: [(names[0], "rad"), (names[1], "rad")],
                value: Value::LogDet,
                curves: &curves,
                path: None,
                title: &title,
            },
            &file,
        )?;
        let segments: Vec<String> = curves
            .iter()
            .map(|c| format!("{}: {}", plot::family_label(c.family), c.segments.len()))
            .collect();
        println!("{} ({})", file.display(), segments.join("; "));
    }
    Ok(())
}

/// Errors as one line and exit code 2 (`support/exit.rs`).
fn main() -> std::process::ExitCode {
    exit::report(run(), |e| e)
}
