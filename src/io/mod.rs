//! Input and output: URDF loading, TOML scenes, and the Rerun recording of a run (feature
//! `rerun`).

#[cfg(feature = "rerun")]
pub mod log;
pub mod scene;
pub mod srdf;
pub mod urdf;
pub mod urdf_xml;
