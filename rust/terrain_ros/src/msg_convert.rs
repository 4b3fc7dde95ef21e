//! Message ↔ core conversions. Everything a message claims about its own layout is checked
//! before a byte is read: a malformed message is an error, never a panic.

use crate::msgs::sensor_msgs::{PointCloud2, PointField};
use terrain_core::cost_grid::CostGrid;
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
    #[error("PointCloud2 field \"label\" has datatype {datatype} at offset {offset} (point_step {point_step}); expected UINT8 (2) inside the point")]
    LabelField { datatype: u8, offset: u32, point_step: u32 },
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
    Ok(finite_points(msg, true, |_| ())?.0)
}

/// [`cloud_from_msg`] without the pixels (`pixel` is `None`): for a consumer that never asks
/// where in the image a point was seen (the ground fit), a third less to write per point.
pub fn points_from_msg(msg: &PointCloud2) -> Result<PointCloud, ConvertError> {
    Ok(finite_points(msg, false, |_| ())?.0)
}

/// A cloud's finite points as depths alone: what a monitor of stereo coverage and range needs.
#[derive(Debug, Clone, PartialEq)]
pub struct Depths {
    /// Optical-axis depth z of each finite point, in scan order [m].
    pub z_m: Vec<f32>,
    /// Organized width × height, when the cloud has one.
    pub organized: Option<(u32, u32)>,
}

/// The finite points' depths of a cloud, without building the points.
pub fn depths_from_msg(msg: &PointCloud2) -> Result<Depths, ConvertError> {
    let layout = Layout::checked(msg)?;
    let mut z_m = Vec::with_capacity(layout.points);
    layout.each_finite_point(msg, |_, _, p| z_m.push(p.2));
    Ok(Depths { z_m, organized: layout.organized })
}

/// The finite x, y, z points (with their pixels when organized and `pixels` asked for) and
/// `extra` of each such point's bytes.
fn finite_points<T>(
    msg: &PointCloud2,
    pixels: bool,
    mut extra: impl FnMut(&[u8]) -> T,
) -> Result<(PointCloud, Vec<T>), ConvertError> {
    let layout = Layout::checked(msg)?;
    let mut cloud = PointCloud {
        frame_id: msg.header.frame_id.clone(),
        points: Vec::with_capacity(layout.points),
        pixel: layout.organized.filter(|_| pixels).map(|_| Vec::with_capacity(layout.points)),
        organized: layout.organized,
    };
    let mut extras = Vec::with_capacity(layout.points);
    layout.each_finite_point(msg, |col, row, p| {
        cloud.points.push(Point3f::new(p.0, p.1, p.2));
        if let Some(px) = cloud.pixel.as_mut() {
            px.push((col, row));
        }
        extras.push(extra(p.3));
    });
    Ok((cloud, extras))
}

/// A cloud's layout, every claim of it checked against its bytes: only then is anything
/// allocated for its points (a message may claim any width and height).
struct Layout {
    x: Field,
    y: Field,
    z: Field,
    row_bytes: usize,
    /// width × height: at most this many points [points].
    points: usize,
    /// width × height of an organized cloud (`height > 1`, as `stereo_image_proc` publishes).
    organized: Option<(u32, u32)>,
}

impl Layout {
    fn checked(msg: &PointCloud2) -> Result<Layout, ConvertError> {
        let (w, h, step) = (msg.width, msg.height, msg.point_step);
        let [x, y, z] = [find(&msg.fields, "x", step)?, find(&msg.fields, "y", step)?, find(&msg.fields, "z", step)?];
        let row_bytes = (w as u64) * (step as u64);
        if (msg.row_step as u64) < row_bytes {
            return Err(ConvertError::RowStep { row_step: msg.row_step, width: w, point_step: step });
        }
        let need = if h == 0 || w == 0 { 0 } else { (h as u64 - 1) * msg.row_step as u64 + row_bytes };
        if (msg.data.len() as u64) < need {
            return Err(ConvertError::Truncated { got: msg.data.len(), need: need as usize, width: w, height: h });
        }
        // The data holds every claimed row, and a point at least its 4-byte x: width × height
        // is bounded by the message's own size.
        let points = (w as usize) * (h as usize);
        Ok(Layout { x, y, z, row_bytes: row_bytes as usize, points, organized: (h > 1).then_some((w, h)) })
    }

    /// The one walk over a checked cloud's bytes: `each` given the column, row, x, y, z and
    /// bytes of every point whose x, y, z are finite.
    fn each_finite_point<'m>(&self, msg: &'m PointCloud2, mut each: impl FnMut(u32, u32, (f32, f32, f32, &'m [u8]))) {
        let (fx, fy, fz, big) = (self.x, self.y, self.z, msg.is_bigendian);
        if !big && !fx.f64 && !fy.f64 && !fz.f64 {
            // What camera drivers and stereo_image_proc send: little-endian float32 x, y, z.
            let le = |p: &[u8], at: usize| f32::from_le_bytes(p[at..at + 4].try_into().unwrap());
            walk(msg, self.row_bytes, |p| (le(p, fx.offset), le(p, fy.offset), le(p, fz.offset)), &mut each);
        } else {
            walk(msg, self.row_bytes, |p| (read(p, fx, big), read(p, fy, big), read(p, fz, big)), &mut each);
        }
    }
}

/// Each point of a checked cloud whose x, y, z (read by `xyz`) are finite: its column, row,
/// coordinates and bytes. One function for both readers, so each is compiled into its loop.
fn walk<'m>(
    msg: &'m PointCloud2,
    row_bytes: usize,
    xyz: impl Fn(&[u8]) -> (f32, f32, f32),
    mut each: impl FnMut(u32, u32, (f32, f32, f32, &'m [u8])),
) {
    // No points in a row: the layout check asked for no bytes, so no row may be sliced (a
    // zero-width cloud may claim any height and row_step over empty data).
    if row_bytes == 0 {
        return;
    }
    for row in 0..msg.height as usize {
        let base = row * msg.row_step as usize;
        for (col, p) in msg.data[base..base + row_bytes].chunks_exact(msg.point_step as usize).enumerate() {
            let (x, y, z) = xyz(p);
            if x.is_finite() && y.is_finite() && z.is_finite() {
                each(col as u32, row as u32, (x, y, z, p));
            }
        }
    }
}

/// Keeps the points (and their pixels) where `keep` is true.
fn retain_points(cloud: &mut PointCloud, keep: &[bool]) {
    let mut k = keep.iter();
    cloud.points.retain(|_| *k.next().unwrap());
    if let Some(px) = cloud.pixel.as_mut() {
        let mut k = keep.iter();
        px.retain(|_| *k.next().unwrap());
    }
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
        let p = points_from_msg(&cloud()).unwrap();
        assert_eq!((p.points, p.pixel, p.organized), (c.points, None, Some((2, 2))));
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
        // No points in a row but many rows over no data (a fuzz campaign's): empty, not a panic.
        let m = PointCloud2 { height: 480, width: 0, row_step: 7680, ..m };
        assert!(cloud_from_msg(&m).unwrap().is_empty());
        let m = PointCloud2 { height: 0, width: 640, row_step: 10240, ..m };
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
pub fn labelled_cloud_msg(
    cloud: &PointCloud,
    heights: &[f32],
    labels: &[u8],
    header: crate::msgs::std_msgs::Header,
) -> PointCloud2 {
    const STEP: u32 = 20; // 4 x float32 + uint8, padded to a multiple of 4
    let f = |name: &str, offset, datatype| PointField { name: name.into(), offset, datatype, count: 1 };
    let n = cloud.points.len().min(heights.len()).min(labels.len());
    let mut data = vec![0u8; n * STEP as usize];
    for (((out, p), h), &l) in data.chunks_exact_mut(STEP as usize).zip(&cloud.points).zip(heights).zip(labels) {
        for (o, v) in out.chunks_exact_mut(4).zip([p.x, p.y, p.z, *h]) {
            o.copy_from_slice(&v.to_le_bytes());
        }
        out[16] = l;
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

/// An organized `sensor_msgs/PointCloud2` of x, y, z (float32, little-endian), one point per
/// pixel of the cloud's `organized` size and NaN where it has none — the layout
/// `stereo_image_proc` publishes as `points2`. A cloud without pixels is sent unorganized.
pub fn organized_cloud_msg(cloud: &PointCloud, header: crate::msgs::std_msgs::Header) -> PointCloud2 {
    const STEP: u32 = 12;
    let f = |name: &str, offset| PointField { name: name.into(), offset, datatype: PointField::FLOAT32, count: 1 };
    let (w, h) = match (cloud.organized, &cloud.pixel) {
        (Some(size), Some(_)) => size,
        _ => (cloud.points.len() as u32, 1),
    };
    // Written as bytes at once (NaN, then each point at its pixel): no float copy of the whole
    // cloud to convert afterwards, and no zeroing before the NaNs.
    let nan: [u8; STEP as usize] = std::array::from_fn(|i| f32::NAN.to_le_bytes()[i % 4]);
    let mut data = nan.repeat((w * h) as usize);
    for (i, p) in cloud.points.iter().enumerate() {
        let k = match (&cloud.pixel, cloud.organized) {
            (Some(px), Some(_)) => (px[i].1 * w + px[i].0) as usize,
            _ => i,
        };
        let at = k * STEP as usize;
        for (o, v) in data[at..at + STEP as usize].chunks_exact_mut(4).zip([p.x, p.y, p.z]) {
            o.copy_from_slice(&v.to_le_bytes());
        }
    }
    PointCloud2 {
        header,
        height: h,
        width: w,
        fields: vec![f("x", 0), f("y", 4), f("z", 8)],
        is_bigendian: false,
        point_step: STEP,
        row_step: STEP * w,
        data,
        is_dense: false,
    }
}

/// Float32 values as little-endian bytes, the layout every message here declares.
pub fn le_bytes(values: &[f32]) -> Vec<u8> {
    if cfg!(target_endian = "little") {
        // The floats' own bytes are their little-endian bytes: one copy.
        return bytemuck::cast_slice(values).to_vec();
    }
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// The finite points of a labelled cloud with their heights above the ground [m] (the inverse
/// of [`labelled_cloud_msg`]; any cloud with x, y, z and a float `height` field will do).
pub fn labelled_from_msg(msg: &PointCloud2) -> Result<(PointCloud, Vec<f32>), ConvertError> {
    let fh = find(&msg.fields, "height", msg.point_step)?;
    let (mut cloud, mut heights) = finite_points(msg, true, |p| read(p, fh, msg.is_bigendian))?;
    if !heights.iter().all(|h| h.is_finite()) {
        retain_points(&mut cloud, &heights.iter().map(|h| h.is_finite()).collect::<Vec<_>>());
        heights.retain(|h| h.is_finite());
    }
    Ok((cloud, heights))
}

/// The finite points of a labelled cloud with their `label` codes ([`LABEL_TRAVERSABLE`],
/// [`LABEL_OBSTACLE`]), for tools that look at what stereo labelled (overlays, evaluation).
pub fn labels_from_msg(msg: &PointCloud2) -> Result<(PointCloud, Vec<u8>), ConvertError> {
    let f = msg.fields.iter().find(|f| f.name == "label").ok_or(ConvertError::MissingField("label"))?;
    if f.datatype != PointField::UINT8 || f.offset >= msg.point_step {
        return Err(ConvertError::LabelField { datatype: f.datatype, offset: f.offset, point_step: msg.point_step });
    }
    let at = f.offset as usize;
    finite_points(msg, true, |p| p[at])
}

#[cfg(test)]
mod labelled_tests {
    use super::*;

    #[test]
    fn a_cloud_claiming_more_points_than_its_bytes_is_refused_before_anything_is_allocated() {
        let mut msg = organized_cloud_msg(
            &PointCloud {
                points: vec![Point3f::new(1.0, 2.0, 3.0)],
                pixel: Some(vec![(0, 0)]),
                organized: Some((1, 2)),
                ..Default::default()
            },
            Default::default(),
        );
        (msg.width, msg.height) = (u32::MAX, u32::MAX);
        assert!(matches!(cloud_from_msg(&msg), Err(ConvertError::RowStep { .. })));
        assert!(matches!(depths_from_msg(&msg), Err(ConvertError::RowStep { .. })));
        // One point a row, four billion rows, 24 bytes: allocating for the claim would abort.
        msg.width = 1;
        assert!(matches!(cloud_from_msg(&msg), Err(ConvertError::Truncated { .. })));
        assert!(matches!(depths_from_msg(&msg), Err(ConvertError::Truncated { .. })));
        msg.point_step = 0;
        assert!(matches!(depths_from_msg(&msg), Err(ConvertError::FieldOutsidePoint { .. })));
    }

    #[test]
    fn organized_cloud_reads_back_with_nan_where_no_point_is() {
        let cloud = PointCloud {
            points: vec![Point3f::new(1.0, 2.0, 3.0), Point3f::new(-1.0, 0.5, 7.0)],
            pixel: Some(vec![(2, 0), (0, 1)]),
            organized: Some((3, 2)),
            ..Default::default()
        };
        let msg = organized_cloud_msg(&cloud, Default::default());
        assert_eq!((msg.width, msg.height, msg.point_step, msg.row_step, msg.data.len()), (3, 2, 12, 36, 72));
        let xyz: Vec<f32> = msg.data.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        assert_eq!(&xyz[6..9], &[1.0, 2.0, 3.0]);
        assert_eq!(&xyz[9..12], &[-1.0, 0.5, 7.0]);
        assert_eq!(xyz.iter().filter(|v| v.is_nan()).count(), 12, "the four pixels without a point");
        let back = cloud_from_msg(&msg).unwrap();
        assert_eq!((back.points, back.pixel), (cloud.points.clone(), cloud.pixel.clone()));
        let depths = depths_from_msg(&msg).unwrap();
        assert_eq!(depths, Depths { z_m: vec![3.0, 7.0], organized: Some((3, 2)) }, "the finite points' z, in order");
        // Without pixels it goes out unorganized, in order.
        let flat = PointCloud { points: cloud.points.clone(), ..Default::default() };
        let msg = organized_cloud_msg(&flat, Default::default());
        assert_eq!((msg.width, msg.height), (2, 1));
        assert_eq!(cloud_from_msg(&msg).unwrap().points, cloud.points);
    }

    #[test]
    fn labelled_cloud_reads_back() {
        let cloud = PointCloud {
            points: vec![Point3f::new(1.0, 2.0, 3.0), Point3f::new(-1.0, 0.5, 7.0)],
            ..Default::default()
        };
        let msg = labelled_cloud_msg(&cloud, &[0.01, 0.4], &[LABEL_TRAVERSABLE, LABEL_OBSTACLE], Default::default());
        assert_eq!(msg.data.len(), 40);
        let back = cloud_from_msg(&msg).unwrap();
        assert_eq!(back.points, cloud.points);
        assert_eq!(f32::from_le_bytes(msg.data[32..36].try_into().unwrap()), 0.4);
        assert_eq!(msg.data[36], LABEL_OBSTACLE);
        let (c, h) = labelled_from_msg(&msg).unwrap();
        assert_eq!((c.points, h), (cloud.points.clone(), vec![0.01, 0.4]));
        let (c, l) = labels_from_msg(&msg).unwrap();
        assert_eq!((c.points, l), (cloud.points.clone(), vec![LABEL_TRAVERSABLE, LABEL_OBSTACLE]));
        // A big-endian cloud reads the same points, and a label field at another offset is read
        // there (here it overlaps x's first byte, so the "labels" are those bytes).
        let mut be = msg.clone();
        be.is_bigendian = true;
        be.fields[4].offset = 0; // the label field now sits in x's first byte: still a u8
        for p in be.data.chunks_exact_mut(20) {
            for k in 0..4 {
                let v = f32::from_le_bytes(p[4 * k..4 * k + 4].try_into().unwrap());
                p[4 * k..4 * k + 4].copy_from_slice(&v.to_be_bytes());
            }
        }
        let (c, l) = labels_from_msg(&be).unwrap();
        assert_eq!(c.points, cloud.points);
        assert_eq!(l, [1.0f32.to_be_bytes()[0], (-1.0f32).to_be_bytes()[0]]);
        let mut wrong = msg.clone();
        wrong.fields[4].datatype = PointField::FLOAT32;
        assert!(matches!(labels_from_msg(&wrong), Err(ConvertError::LabelField { datatype: 7, .. })));
        let mut outside = msg.clone();
        outside.fields[4].offset = 20;
        assert!(matches!(labels_from_msg(&outside), Err(ConvertError::LabelField { offset: 20, .. })));
        // A plain stereo cloud has no heights: an error, not zeros.
        let plain = PointCloud2 { fields: msg.fields[..3].to_vec(), ..msg };
        assert_eq!(labelled_from_msg(&plain).unwrap_err(), ConvertError::MissingField("height"));
    }
}

/// Errors of image-shaped inputs (depth and disparity images, camera info).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ImageError {
    #[error("image encoding {0:?} is not supported here (expected {1})")]
    Encoding(String, &'static str),
    #[error("image {width}x{height} with step {step} does not fit its {len} bytes")]
    Size { width: u32, height: u32, step: u32, len: usize },
    #[error("image {0}x{1} has no pixels")]
    Empty(u32, u32),
    #[error("camera_info is {0}x{1} but the image is {2}x{3}")]
    InfoMismatch(u32, u32, u32, u32),
    #[error("camera_info has no usable projection (fx = {0}, fy = {1})")]
    BadInfo(f64, f64),
    #[error("camera_info's principal point ({0}, {1}) is not finite")]
    BadCentre(f64, f64),
    #[error("camera_info is {0}x{1}: a camera of no pixels")]
    NoSize(u32, u32),
    /// Well-formed but no camera ([`crate::sense::projection_problem`]'s reason).
    #[error("camera_info makes no sense: {0}")]
    Nonsense(String),
}

/// The rectified pinhole camera of a `CameraInfo` (from its projection matrix P).
pub fn camera_from_info(
    info: &crate::msgs::sensor_msgs::CameraInfo,
) -> Result<terrain_core::PinholeCamera, ImageError> {
    let (fx, fy) = (info.P[0], info.P[5]);
    if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0) {
        return Err(ImageError::BadInfo(fx, fy));
    }
    if !(info.P[2].is_finite() && info.P[6].is_finite()) {
        return Err(ImageError::BadCentre(info.P[2], info.P[6]));
    }
    if info.width == 0 || info.height == 0 {
        return Err(ImageError::NoSize(info.width, info.height));
    }
    if let Some(why) = crate::sense::projection_problem(info) {
        return Err(ImageError::Nonsense(why));
    }
    Ok(terrain_core::PinholeCamera { width: info.width, height: info.height, fx, fy, cx: info.P[2], cy: info.P[6] })
}

/// A `32FC1` image's values, row-major without padding (confidence, novelty, depth [m]).
pub fn f32_image(img: &crate::msgs::sensor_msgs::Image) -> Result<Vec<f32>, ImageError> {
    if img.encoding != "32FC1" {
        return Err(ImageError::Encoding(img.encoding.clone(), "32FC1"));
    }
    float32_pixels(img)
}

/// A `mono8` image's bytes, row-major without padding (class ids, costs).
pub fn mono8_image(img: &crate::msgs::sensor_msgs::Image) -> Result<Vec<u8>, ImageError> {
    if img.encoding != "mono8" {
        return Err(ImageError::Encoding(img.encoding.clone(), "mono8"));
    }
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    check_rows(img, 1)?;
    let mut out = Vec::with_capacity(w * h);
    for v in 0..h {
        out.extend_from_slice(&img.data[v * step..v * step + w]);
    }
    Ok(out)
}

/// The floats of a 4-byte-a-pixel image (`32FC1`), row-major without padding, in the byte
/// order it declares: each row's bytes copied at once, swapped only when that order is not
/// this machine's.
fn float32_pixels(img: &crate::msgs::sensor_msgs::Image) -> Result<Vec<f32>, ImageError> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    check_rows(img, 4)?;
    let mut out = vec![0.0f32; w * h];
    if w == 0 {
        return Ok(out);
    }
    let swap = (img.is_bigendian != 0) != cfg!(target_endian = "big");
    for (v, row) in out.chunks_exact_mut(w).enumerate() {
        bytemuck::cast_slice_mut::<f32, u8>(row).copy_from_slice(&img.data[v * step..v * step + 4 * w]);
        if swap {
            row.iter_mut().for_each(|x| *x = f32::from_bits(x.to_bits().swap_bytes()));
        }
    }
    Ok(out)
}

/// Refuses an image whose rows of `bytes_per` bytes a pixel do not fit its step and data.
fn check_rows(img: &crate::msgs::sensor_msgs::Image, bytes_per: usize) -> Result<(), ImageError> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    if w.checked_mul(bytes_per).is_none_or(|row| step < row) || step.checked_mul(h).is_none_or(|n| n > img.data.len()) {
        return Err(ImageError::Size { width: img.width, height: img.height, step: img.step, len: img.data.len() });
    }
    Ok(())
}

fn pixel_f32(
    img: &crate::msgs::sensor_msgs::Image,
    bytes_per: usize,
    decode: impl Fn(&[u8]) -> f32,
) -> Result<Vec<f32>, ImageError> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    check_rows(img, bytes_per)?;
    let mut out = Vec::with_capacity(w * h);
    for v in 0..h {
        out.extend(img.data[v * step..v * step + w * bytes_per].chunks_exact(bytes_per).map(&decode));
    }
    Ok(out)
}

fn organized_from_depth(depth: &[f32], cam: &terrain_core::PinholeCamera, frame_id: &str) -> PointCloud {
    let mut cloud = PointCloud {
        frame_id: frame_id.into(),
        organized: Some((cam.width, cam.height)),
        pixel: Some(Vec::new()),
        ..Default::default()
    };
    for v in 0..cam.height {
        for u in 0..cam.width {
            let z = depth[(v * cam.width + u) as usize];
            if z.is_finite() && z > 0.0 {
                let r = cam.ray(u as f64, v as f64);
                cloud.points.push(Point3f::new(r.x as f32 * z, r.y as f32 * z, z));
                cloud.pixel.as_mut().unwrap().push((u, v));
            }
        }
    }
    cloud
}

/// Points from a depth image (`32FC1` in metres or `16UC1` in millimetres, as ROS depth
/// cameras publish) through its camera's intrinsics. 0 and NaN are "no depth".
pub fn cloud_from_depth_image(
    img: &crate::msgs::sensor_msgs::Image,
    info: &crate::msgs::sensor_msgs::CameraInfo,
) -> Result<PointCloud, ImageError> {
    let cam = camera_from_info(info)?;
    if (cam.width, cam.height) != (img.width, img.height) {
        return Err(ImageError::InfoMismatch(cam.width, cam.height, img.width, img.height));
    }
    let be = img.is_bigendian != 0;
    let depth = match img.encoding.as_str() {
        "32FC1" => float32_pixels(img)?,
        "16UC1" | "mono16" => pixel_f32(img, 2, |b| {
            let a: [u8; 2] = b.try_into().unwrap();
            (if be { u16::from_be_bytes(a) } else { u16::from_le_bytes(a) }) as f32 / 1000.0
        })?,
        e => return Err(ImageError::Encoding(e.into(), "32FC1 [m] or 16UC1 [mm]")),
    };
    Ok(organized_from_depth(&depth, &cam, &img.header.frame_id))
}

/// Points from a `stereo_msgs/DisparityImage`: z = f·T / d, with the left camera's centre from
/// its `CameraInfo`. Disparities outside [min_disparity, max_disparity] are "no depth".
pub fn cloud_from_disparity_image(
    msg: &crate::msgs::stereo_msgs::DisparityImage,
    info: &crate::msgs::sensor_msgs::CameraInfo,
) -> Result<PointCloud, ImageError> {
    let cam = camera_from_info(info)?;
    let img = &msg.image;
    if (cam.width, cam.height) != (img.width, img.height) {
        return Err(ImageError::InfoMismatch(cam.width, cam.height, img.width, img.height));
    }
    let disp = f32_image(img)?;
    let ft = msg.f * msg.T;
    let depth: Vec<f32> = disp
        .iter()
        .map(|&d| {
            if d.is_finite() && d > 0.0 && d >= msg.min_disparity && d <= msg.max_disparity {
                ft / d
            } else {
                f32::NAN
            }
        })
        .collect();
    Ok(organized_from_depth(&depth, &cam, &img.header.frame_id))
}

#[cfg(test)]
mod image_tests {
    use super::*;
    use crate::msgs::sensor_msgs::{CameraInfo, Image};
    use crate::msgs::stereo_msgs::DisparityImage;

    #[test]
    fn float_pixels_go_out_as_little_endian_bytes() {
        let v = [1.5f32, -2.0, f32::NAN, 3.25e-7];
        let want: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        assert_eq!(le_bytes(&v), want);
        assert_eq!(le_bytes(&[]), Vec::<u8>::new());
    }

    fn info(w: u32, h: u32) -> CameraInfo {
        let mut i = CameraInfo { width: w, height: h, ..Default::default() };
        i.P = [100.0, 0.0, 1.5, 0.0, 0.0, 100.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        i
    }

    #[test]
    fn depth_images_in_metres_and_millimetres() {
        let f32img = Image {
            width: 4,
            height: 2,
            encoding: "32FC1".into(),
            step: 16,
            data: [2.0f32, 0.0, f32::NAN, 4.0, 1.0, 1.0, 1.0, 1.0].iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        };
        let c = cloud_from_depth_image(&f32img, &info(4, 2)).unwrap();
        assert_eq!(c.len(), 6);
        assert_eq!(c.points[0], Point3f::new(-0.03, -0.02, 2.0)); // (0 - 1.5)/100 * 2, (0 - 1)/100 * 2
        let mm = Image {
            width: 2,
            height: 1,
            encoding: "16UC1".into(),
            step: 4,
            data: [1500u16, 0].iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        };
        let mut i = info(2, 1);
        i.P[2] = 0.0;
        i.P[6] = 0.0;
        assert_eq!(cloud_from_depth_image(&mm, &i).unwrap().points, vec![Point3f::new(0.0, 0.0, 1.5)]);
    }

    #[test]
    fn disparity_image_to_depth() {
        let img = Image {
            width: 2,
            height: 1,
            encoding: "32FC1".into(),
            step: 8,
            data: [10.0f32, -1.0].iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        };
        let msg = DisparityImage {
            image: img,
            f: 100.0,
            T: 0.12,
            min_disparity: 0.0,
            max_disparity: 64.0,
            ..Default::default()
        };
        let c = cloud_from_disparity_image(&msg, &info(2, 1)).unwrap();
        assert_eq!(c.len(), 1);
        assert!((c.points[0].z - 1.2).abs() < 1e-6);
    }

    #[test]
    fn bad_images_are_errors() {
        let img =
            Image { width: 4, height: 2, encoding: "32FC1".into(), step: 16, data: vec![0; 20], ..Default::default() };
        assert!(matches!(cloud_from_depth_image(&img, &info(4, 2)), Err(ImageError::Size { .. })));
        let img =
            Image { width: 4, height: 2, encoding: "rgb8".into(), step: 12, data: vec![0; 24], ..Default::default() };
        assert!(matches!(cloud_from_depth_image(&img, &info(4, 2)), Err(ImageError::Encoding(..))));
        let img =
            Image { width: 4, height: 2, encoding: "32FC1".into(), step: 16, data: vec![0; 32], ..Default::default() };
        assert_eq!(cloud_from_depth_image(&img, &info(5, 2)).unwrap_err(), ImageError::InfoMismatch(5, 2, 4, 2));
        assert!(matches!(
            cloud_from_depth_image(&img, &CameraInfo { width: 4, height: 2, ..Default::default() }),
            Err(ImageError::BadInfo(..))
        ));
    }

    #[test]
    fn camera_infos_of_no_size_or_no_centre_are_refused() {
        // #17: accepted silently before.
        let mut nan = info(640, 480);
        nan.P[2] = f64::NAN;
        assert_eq!(
            camera_from_info(&nan).unwrap_err().to_string(),
            "camera_info's principal point (NaN, 1) is not finite"
        );
        nan.P[6] = f64::INFINITY;
        nan.P[2] = 320.0;
        assert!(matches!(camera_from_info(&nan), Err(ImageError::BadCentre(..))));
        assert_eq!(camera_from_info(&info(0, 0)).unwrap_err(), ImageError::NoSize(0, 0));
        assert_eq!(camera_from_info(&info(640, 0)).unwrap_err(), ImageError::NoSize(640, 0));
        assert!(camera_from_info(&info(640, 480)).is_ok());
    }
}

/// The pixels of an `rgb8`, `bgr8` or `mono8` image as interleaved RGB (width, height, bytes).
pub fn rgb_from_image(msg: &crate::msgs::sensor_msgs::Image) -> Result<(usize, usize, Vec<u8>), ImageError> {
    use terrain_core::raster::{rgb_from_pixels, PixelsError};
    let (w, h) = (msg.width as usize, msg.height as usize);
    match rgb_from_pixels(&msg.encoding, w, h, msg.step as usize, &msg.data) {
        Ok(rgb) => Ok((w, h, rgb)),
        Err(PixelsError::Encoding(e)) => Err(ImageError::Encoding(e, "rgb8, bgr8 or mono8")),
        Err(PixelsError::Size { .. }) => {
            Err(ImageError::Size { width: msg.width, height: msg.height, step: msg.step, len: msg.data.len() })
        }
        Err(PixelsError::Empty { .. }) => Err(ImageError::Empty(msg.width, msg.height)),
    }
}

/// An image message of `encoding` (`mono8`, `rgb8` or `32FC1`) from raw row-major bytes.
pub fn image_msg(
    header: crate::msgs::std_msgs::Header,
    width: usize,
    height: usize,
    encoding: &str,
    data: Vec<u8>,
) -> crate::msgs::sensor_msgs::Image {
    let bpp = match encoding {
        "rgb8" => 3,
        "32FC1" => 4,
        _ => 1,
    };
    crate::msgs::sensor_msgs::Image {
        header,
        width: width as u32,
        height: height as u32,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: (width * bpp) as u32,
        data,
    }
}

#[cfg(test)]
mod rgb_tests {
    use super::*;
    use crate::msgs::sensor_msgs::Image;

    #[test]
    fn encodings_and_padding() {
        // 2x1 bgr8 with a 2-byte row padding.
        let img = Image {
            width: 2,
            height: 1,
            encoding: "bgr8".into(),
            step: 8,
            data: vec![1, 2, 3, 4, 5, 6, 0, 0],
            ..Default::default()
        };
        assert_eq!(rgb_from_image(&img).unwrap(), (2, 1, vec![3, 2, 1, 6, 5, 4]));
        let bad =
            Image { width: 2, height: 1, encoding: "bgr8".into(), step: 6, data: vec![1, 2, 3], ..Default::default() };
        assert!(matches!(rgb_from_image(&bad), Err(ImageError::Size { .. })));
        let yuv =
            Image { width: 2, height: 1, encoding: "yuv422".into(), step: 4, data: vec![0; 4], ..Default::default() };
        assert!(matches!(rgb_from_image(&yuv), Err(ImageError::Encoding(..))));
        let empty =
            crate::msgs::sensor_msgs::Image { width: 0, height: 480, encoding: "rgb8".into(), ..Default::default() };
        assert_eq!(rgb_from_image(&empty).unwrap_err().to_string(), "image 0x480 has no pixels");
    }

    #[test]
    fn scalar_images() {
        let data: Vec<u8> = [0.25f32, -1.0].iter().flat_map(|v| v.to_le_bytes()).chain([9, 9]).collect();
        let img = Image { width: 2, height: 1, encoding: "32FC1".into(), step: 10, data, ..Default::default() };
        assert_eq!(f32_image(&img).unwrap(), vec![0.25, -1.0]);
        assert!(matches!(mono8_image(&img), Err(ImageError::Encoding(..))));
        let short = Image { data: vec![0; 4], ..img.clone() };
        assert!(matches!(f32_image(&short), Err(ImageError::Size { .. })));
        // Two padded rows, in big-endian byte order: each row from its own step, each float
        // swapped.
        let values = [0.25f32, -1.0, 3.5, f32::MIN_POSITIVE];
        let rows: Vec<u8> = values
            .chunks(2)
            .flat_map(|r| r.iter().flat_map(|v| v.to_be_bytes()).chain([7, 7]).collect::<Vec<_>>())
            .collect();
        let big = Image { height: 2, is_bigendian: 1, data: rows, ..img.clone() };
        assert_eq!(f32_image(&big).unwrap(), values);
        assert!(matches!(f32_image(&Image { height: 3, ..big }), Err(ImageError::Size { .. })));
        let m = Image {
            width: 2,
            height: 2,
            encoding: "mono8".into(),
            step: 3,
            data: vec![1, 2, 0, 3, 4, 0],
            ..Default::default()
        };
        assert_eq!(mono8_image(&m).unwrap(), vec![1, 2, 3, 4]);
        assert!(matches!(mono8_image(&Image { step: 1, ..m }), Err(ImageError::Size { .. })));
    }
}

/// A cost grid (costmap_2d scale, row-major from the lower-left corner) as a
/// `nav_msgs/OccupancyGrid` in `header.frame_id` (the odom frame for the rolling map).
pub fn occupancy_grid_msg(
    costs: &[i8],
    g: &terrain_core::grid_geometry::GridGeometry,
    header: crate::msgs::std_msgs::Header,
) -> crate::msgs::nav_msgs::OccupancyGrid {
    let mut m =
        crate::msgs::nav_msgs::OccupancyGrid { header: header.clone(), data: costs.to_vec(), ..Default::default() };
    m.info.map_load_time = header.stamp;
    m.info.resolution = g.resolution_m as f32;
    m.info.width = g.width as u32;
    m.info.height = g.height as u32;
    m.info.origin.position.x = g.origin_x_m;
    m.info.origin.position.y = g.origin_y_m;
    m.info.origin.orientation.w = 1.0;
    m
}

/// A `nav_msgs/OccupancyGrid` as a [`CostGrid`], checked: a positive finite resolution, a size
/// that matches the cells it holds, every cell a cost (−1 unknown, 0..100), an axis-aligned
/// finite origin. The one decoder of cost maps: the planner and the tools read maps through it.
pub fn cost_grid_from_msg(m: &crate::msgs::nav_msgs::OccupancyGrid) -> Result<CostGrid, String> {
    let i = &m.info;
    let o = &i.origin.orientation;
    if !(i.resolution > 0.0 && i.resolution.is_finite()) || i.width == 0 || i.height == 0 {
        return Err(format!("map has resolution {} and size {}x{}", i.resolution, i.width, i.height));
    }
    if (i.width as usize) * (i.height as usize) != m.data.len() {
        return Err(format!("map is {}x{} but holds {} cells", i.width, i.height, m.data.len()));
    }
    if let Some((at, c)) = m.data.iter().enumerate().find(|(_, &c)| !terrain_core::cost::is_cost(c)) {
        return Err(format!("cell {at} holds {c}: not a cost (-1 unknown, 0..100)"));
    }
    if (o.x.abs() + o.y.abs() + o.z.abs()) > 1e-6
        || !i.origin.position.x.is_finite()
        || !i.origin.position.y.is_finite()
    {
        return Err("map origin is rotated or not finite: only axis-aligned maps are supported".into());
    }
    let geometry = terrain_core::grid_geometry::GridGeometry {
        resolution_m: i.resolution as f64,
        width: i.width as usize,
        height: i.height as usize,
        origin_x_m: i.origin.position.x,
        origin_y_m: i.origin.position.y,
    };
    Ok(CostGrid { geometry, costs: m.data.clone() })
}

#[cfg(test)]
mod grid_tests {
    use super::*;
    use terrain_core::cost::{LETHAL, UNKNOWN};
    use terrain_core::grid_geometry::GridGeometry;

    #[test]
    fn occupancy_grid_layout() {
        let g = GridGeometry { resolution_m: 0.1, width: 3, height: 2, origin_x_m: -0.15, origin_y_m: 2.0 };
        let costs = [0, 0, LETHAL, UNKNOWN, 0, 0];
        let m = occupancy_grid_msg(
            &costs,
            &g,
            crate::msgs::std_msgs::Header { frame_id: "odom".into(), ..Default::default() },
        );
        assert_eq!((m.info.width, m.info.height, m.info.resolution), (3, 2, 0.1));
        assert_eq!(m.data, costs);
        // Cell (x = 2, y = 0) holds the obstacle at odom x = origin + 2.5 cells.
        assert_eq!(g.cell_of(-0.15 + 0.25, 2.05), Some(2));
        assert_eq!(m.header.frame_id, "odom");
        // Decoded again, the same grid (the message holds the resolution as float32).
        let sent = GridGeometry { resolution_m: 0.1f32 as f64, ..g };
        assert_eq!(cost_grid_from_msg(&m).unwrap(), CostGrid { geometry: sent, costs: costs.to_vec() });
    }

    #[test]
    fn a_map_that_lies_about_itself_is_refused() {
        let g = GridGeometry { resolution_m: 0.1, width: 3, height: 2, origin_x_m: 0.0, origin_y_m: 0.0 };
        let good = occupancy_grid_msg(&[0; 6], &g, Default::default());
        let mut short = good.clone();
        short.data.pop();
        assert!(cost_grid_from_msg(&short).unwrap_err().contains("holds 5 cells"));
        let mut not_cost = good.clone();
        not_cost.data[4] = 101;
        assert!(cost_grid_from_msg(&not_cost).unwrap_err().contains("cell 4 holds 101"));
        let mut rotated = good.clone();
        rotated.info.origin.orientation.z = 0.7;
        assert!(cost_grid_from_msg(&rotated).unwrap_err().contains("rotated"));
        let mut no_resolution = good;
        no_resolution.info.resolution = f32::NAN;
        assert!(cost_grid_from_msg(&no_resolution).unwrap_err().contains("resolution NaN"));
    }
}
