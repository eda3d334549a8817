//! A singularity map in Rerun (feature `rerun`), beside the runs:
//!
//! | entity | what |
//! |---|---|
//! | `sweep/picture` | the rendered picture ([`crate::io::plot`]) as an RGB image |
//! | `sweep/det`, `sweep/sigma_min` | the raw values as tensors, dimensions named by the joints |

use rerun::RecordingStream;

use crate::io::log::LogError;
use crate::sweep::Map;

/// Logs `map` (and its rendered picture, an RGB buffer of `size`) as static data.
pub fn log_map(
    rec: &RecordingStream,
    map: &Map,
    names: [&str; 2],
    picture: &[u8],
    size: (u32, u32),
) -> Result<(), LogError> {
    rec.log_static(
        "sweep/picture",
        &rerun::Image::from_rgb24(picture.to_vec(), [size.0, size.1]),
    )?;
    let (na, nb) = map.shape();
    for (entity, values) in [("sweep/det", &map.det), ("sweep/sigma_min", &map.sigma_min)] {
        let data = rerun::datatypes::TensorData::new(
            vec![na as u64, nb as u64],
            rerun::datatypes::TensorBuffer::F64(values.clone().into()),
        )
        .with_dim_names(names);
        rec.log_static(entity, &rerun::Tensor::new(data))?;
    }
    Ok(())
}
