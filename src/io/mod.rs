//! Input and output: URDF loading, TOML scenes, the Rerun recording of a run (feature
//! `rerun`), and singularity maps as CSV and PNG.

#[cfg(feature = "rerun")]
pub mod log;
#[cfg(feature = "rerun")]
pub mod log_map;
pub mod map_csv;
pub mod params;
pub mod plot;
pub mod scene;
pub mod srdf;
pub mod urdf;
pub mod urdf_xml;
