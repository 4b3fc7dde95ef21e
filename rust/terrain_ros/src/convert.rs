//! Message ↔ core conversions. Everything a message claims about its own layout is checked
//! before a byte is read: a malformed message is an error, never a panic.

use crate::msgs::sensor_msgs::{PointCloud2, PointField};
use terrain_core::{Point3f, PointCloud};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConvertError {
    #[error("PointCloud2 has no {0:?} field")]
    MissingField(&'static str),
    #[error("PointCloud2 field {name:?} has datatype {datatype}; expected FLOAT32 (7) or FLOAT64 (8)")]
    FieldType { name: String, datatype: u8 },
    #[error("PointCloud2 field {name:?} (offset {offset}, {size} bytes) does not fit in point_step {point_step}")]
    FieldOutsidePoint { name: String, offset: u32, size: u32, point_step: u32 },
    #[error("PointCloud2 row_step {row_step} is smaller than width {width} x point_step {point_step}")]
    RowStep { row_step: u32, width: u32, point_step: u32 },
    #[error("PointCloud2 data is {got} bytes; {width}x{height} points need {need}")]
    Truncated { got: usize, need: usize, width: u32, height: u32 },
}

#[derive(Clone, Copy)]
struct Field {
    offset: usize,
    f64: bool,
}

fn find(fields: &[PointField], name: &'static str, point_step: u32) -> Result<Field, ConvertError> {
    let f = fields.iter().find(|f| f.name == name).ok_or(ConvertError::MissingField(name))?;
    let size = match f.datatype {
        PointField::FLOAT32 => 4,
        PointField::FLOAT64 => 8,
        d => return Err(ConvertError::FieldType { name: f.name.clone(), datatype: d }),
    };
    if f.offset.checked_add(size).is_none_or(|end| end > point_step) {
        return Err(ConvertError::FieldOutsidePoint { name: f.name.clone(), offset: f.offset, size, point_step });
    }
    Ok(Field { offset: f.offset as usize, f64: size == 8 })
}

fn read(bytes: &[u8], f: Field, big_endian: bool) -> f32 {
    if f.f64 {
        let b: [u8; 8] = bytes[f.offset..f.offset + 8].try_into().unwrap();
        (if big_endian { f64::from_be_bytes(b) } else { f64::from_le_bytes(b) }) as f32
    } else {
        let b: [u8; 4] = bytes[f.offset..f.offset + 4].try_into().unwrap();
        if big_endian {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    }
}

/// The finite x, y, z points of a cloud, with each point's pixel when the cloud is organized
/// (`height > 1`, as `stereo_image_proc` publishes: NaN where disparity was missing).
pub fn cloud_from_msg(msg: &PointCloud2) -> Result<PointCloud, ConvertError> {
    let (w, h, step) = (msg.width, msg.height, msg.point_step);
    let [fx, fy, fz] = [find(&msg.fields, "x", step)?, find(&msg.fields, "y", step)?, find(&msg.fields, "z", step)?];
    let row_bytes = (w as u64) * (step as u64);
    if (msg.row_step as u64) < row_bytes {
        return Err(ConvertError::RowStep { row_step: msg.row_step, width: w, point_step: step });
    }
    let need = if h == 0 || w == 0 { 0 } else { (h as u64 - 1) * msg.row_step as u64 + row_bytes };
    if (msg.data.len() as u64) < need {
        return Err(ConvertError::Truncated { got: msg.data.len(), need: need as usize, width: w, height: h });
    }
    let organized = h > 1;
    let mut cloud = PointCloud {
        frame_id: msg.header.frame_id.clone(),
        points: Vec::with_capacity((w as usize) * (h as usize)),
        pixel: organized.then(Vec::new),
        organized: organized.then_some((w, h)),
    };
    let big = msg.is_bigendian;
    for row in 0..h as usize {
        let base = row * msg.row_step as usize;
        for col in 0..w as usize {
            let at = base + col * step as usize;
            let p = &msg.data[at..at + step as usize];
            let (x, y, z) = (read(p, fx, big), read(p, fy, big), read(p, fz, big));
            if x.is_finite() && y.is_finite() && z.is_finite() {
                cloud.points.push(Point3f::new(x, y, z));
                if let Some(px) = cloud.pixel.as_mut() {
                    px.push((col as u32, row as u32));
                }
            }
        }
    }
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(name: &str, offset: u32, datatype: u8) -> PointField {
        PointField { name: name.into(), offset, datatype, count: 1 }
    }

    /// A 2x2 organized xyz float32 cloud with one NaN point.
    fn cloud() -> PointCloud2 {
        let pts = [[1.0f32, 2.0, 3.0], [f32::NAN, 0.0, 0.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]];
        let mut data = Vec::new();
        for p in pts {
            for v in p {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&[0u8; 4]); // padding, as rgb would sit there
        }
        PointCloud2 {
            height: 2,
            width: 2,
            fields: vec![field("x", 0, 7), field("y", 4, 7), field("z", 8, 7)],
            point_step: 16,
            row_step: 32,
            data,
            is_dense: false,
            ..Default::default()
        }
    }

    #[test]
    fn reads_finite_points_with_their_pixels() {
        let c = cloud_from_msg(&cloud()).unwrap();
        assert_eq!(c.points.len(), 3);
        assert_eq!(c.points[1], Point3f::new(4.0, 5.0, 6.0));
        assert_eq!(c.pixel.unwrap(), vec![(0, 0), (0, 1), (1, 1)]);
        assert_eq!(c.organized, Some((2, 2)));
    }

    #[test]
    fn malformed_clouds_are_errors() {
        let mut m = cloud();
        m.data.truncate(40);
        assert!(matches!(cloud_from_msg(&m), Err(ConvertError::Truncated { .. })));
        let mut m = cloud();
        m.fields[2].datatype = 2;
        assert!(matches!(cloud_from_msg(&m), Err(ConvertError::FieldType { .. })));
        let mut m = cloud();
        m.fields[2].offset = 14;
        assert!(matches!(cloud_from_msg(&m), Err(ConvertError::FieldOutsidePoint { .. })));
        let mut m = cloud();
        m.fields.remove(1);
        assert_eq!(cloud_from_msg(&m), Err(ConvertError::MissingField("y")));
        let mut m = cloud();
        m.row_step = 8;
        assert!(matches!(cloud_from_msg(&m), Err(ConvertError::RowStep { .. })));
        let mut m = cloud();
        m.fields[0].offset = u32::MAX - 1;
        assert!(matches!(cloud_from_msg(&m), Err(ConvertError::FieldOutsidePoint { .. })));
    }

    #[test]
    fn empty_cloud_is_fine() {
        let m = PointCloud2 { fields: cloud().fields, point_step: 16, ..Default::default() };
        assert!(cloud_from_msg(&m).unwrap().is_empty());
    }
}

/// Decodes a serialized ROS message (as stored in a bag: no length prefix) into its rosrust type.
pub fn decode<T: rosrust::Message>(bytes: &[u8]) -> std::io::Result<T> {
    // `RosMsg::decode_slice` expects TCPROS framing (a u32 length first); bags store bare bytes.
    <T as rosrust::RosMsg>::decode(std::io::Cursor::new(bytes))
}


/// Label codes in the labelled cloud's `label` field (uint8).
pub const LABEL_TRAVERSABLE: u8 = 0;
pub const LABEL_OBSTACLE: u8 = 1;

/// A `sensor_msgs/PointCloud2` of x, y, z, `height` (float32, above the ground [m]) and `label`
/// (uint8: [`LABEL_TRAVERSABLE`] or [`LABEL_OBSTACLE`]), unorganized, little-endian — what the
/// stereo ground node publishes for rviz and the cost map.
pub fn labelled_cloud_msg(cloud: &PointCloud, heights: &[f32], labels: &[u8], header: crate::msgs::std_msgs::Header) -> PointCloud2 {
    const STEP: u32 = 20; // 4 x float32 + uint8, padded to a multiple of 4
    let f = |name: &str, offset, datatype| PointField { name: name.into(), offset, datatype, count: 1 };
    let n = cloud.points.len().min(heights.len()).min(labels.len());
    let mut data = Vec::with_capacity(n * STEP as usize);
    for i in 0..n {
        let p = cloud.points[i];
        for v in [p.x, p.y, p.z, heights[i]] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&[labels[i], 0, 0, 0]);
    }
    PointCloud2 {
        header,
        height: 1,
        width: n as u32,
        fields: vec![
            f("x", 0, PointField::FLOAT32),
            f("y", 4, PointField::FLOAT32),
            f("z", 8, PointField::FLOAT32),
            f("height", 12, PointField::FLOAT32),
            f("label", 16, PointField::UINT8),
        ],
        is_bigendian: false,
        point_step: STEP,
        row_step: STEP * n as u32,
        data,
        is_dense: true,
    }
}

#[cfg(test)]
mod labelled_tests {
    use super::*;

    #[test]
    fn labelled_cloud_reads_back() {
        let cloud = PointCloud { points: vec![Point3f::new(1.0, 2.0, 3.0), Point3f::new(-1.0, 0.5, 7.0)], ..Default::default() };
        let msg = labelled_cloud_msg(&cloud, &[0.01, 0.4], &[LABEL_TRAVERSABLE, LABEL_OBSTACLE], Default::default());
        assert_eq!(msg.data.len(), 40);
        let back = cloud_from_msg(&msg).unwrap();
        assert_eq!(back.points, cloud.points);
        assert_eq!(f32::from_le_bytes(msg.data[32..36].try_into().unwrap()), 0.4);
        assert_eq!(msg.data[36], LABEL_OBSTACLE);
    }
}
