//! Fuzz-style: thousands of malformed PointCloud2 messages through the conversion and the
//! ground fit. Each must give an error or "no ground" — never a panic, never a bogus plane.

use terrain_geometry::{GroundParams, GroundPlane};
use terrain_ros::msg_convert::cloud_from_msg;
use terrain_ros::msgs::sensor_msgs::{PointCloud2, PointField};

/// SplitMix64, so every run tries the same clouds.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len() as u64) as usize]
    }
}

/// Half the time a well-formed x/y/z layout whose data is junk, NaN or truncated; otherwise
/// a layout broken in any way at all.
fn random_cloud(rng: &mut Rng) -> PointCloud2 {
    if rng.below(2) == 0 {
        let (w, h) = (rng.pick(&[0u32, 1, 5, 160, 640]), rng.pick(&[1u32, 2, 120]));
        let f = |name: &str, offset| PointField { name: name.into(), offset, datatype: PointField::FLOAT32, count: 1 };
        let full = (w * h * 16) as usize;
        let len = rng.pick(&[full, full, full / 2, full.saturating_sub(1)]);
        let mut msg = PointCloud2 {
            width: w,
            height: h,
            point_step: 16,
            row_step: 16 * w,
            fields: vec![f("x", 0), f("y", 4), f("z", 8)],
            ..Default::default()
        };
        msg.data = junk(rng, len);
        return msg;
    }
    let width = rng.pick(&[0u32, 1, 2, 7, 64, 640, u32::MAX / 2]);
    let height = rng.pick(&[0u32, 1, 2, 3, 480]);
    let point_step = rng.pick(&[0u32, 4, 8, 12, 16, 32, u32::MAX]);
    let row_step = match rng.below(3) {
        0 => width.wrapping_mul(point_step),
        1 => rng.below(1 << 20) as u32,
        _ => u32::MAX,
    };
    let mut fields = Vec::new();
    for name in ["x", "y", "z", "rgb", "intensity"] {
        if rng.below(5) > 0 {
            fields.push(PointField {
                name: name.into(),
                offset: rng.pick(&[0u32, 4, 8, 12, 14, 30, u32::MAX - 3]),
                datatype: rng.pick(&[0u8, 1, 2, 7, 7, 7, 8, 9, 200]),
                count: rng.pick(&[0u32, 1, 3]),
            });
        }
    }
    let len = rng
        .pick(&[0usize, 3, 12, 100, 4096, 200_000])
        .min((width as usize).saturating_mul(height as usize).saturating_mul(16).min(1 << 22));
    let data = junk(rng, len);
    PointCloud2 {
        width,
        height,
        point_step,
        row_step,
        fields,
        data,
        is_bigendian: rng.below(4) == 0,
        is_dense: false,
        ..Default::default()
    }
}

/// Bytes that read as NaN, infinities, arbitrary bit patterns or plausible coordinates.
fn junk(rng: &mut Rng, len: usize) -> Vec<u8> {
    let mut data = vec![0u8; len];
    for chunk in data.chunks_mut(4) {
        let v: f32 = match rng.below(6) {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => -f32::INFINITY,
            3 => f32::from_bits(rng.next() as u32),
            _ => (rng.below(2000) as f32 - 1000.0) * 0.01,
        };
        for (b, s) in chunk.iter_mut().zip(v.to_le_bytes()) {
            *b = s;
        }
    }
    data
}

#[test]
fn malformed_clouds_never_crash() {
    let mut rng = Rng(2024);
    let params = GroundParams::for_camera_pitch(20.0);
    let (mut rejected, mut no_ground, mut planes) = (0, 0, 0);
    for _ in 0..3000 {
        let msg = random_cloud(&mut rng);
        match cloud_from_msg(&msg) {
            Err(_) => rejected += 1,
            Ok(cloud) => {
                assert!(cloud.points.iter().all(|p| p.x.is_finite() && p.y.is_finite() && p.z.is_finite()));
                match GroundPlane::fit(&cloud, &params, None) {
                    Err(_) => no_ground += 1,
                    Ok(g) => {
                        // Random points can line up by chance; what comes back must still be a plane.
                        assert!((g.normal.norm() - 1.0).abs() < 1e-6 && g.height_m.is_finite());
                        planes += 1;
                    }
                }
            }
        }
    }
    eprintln!("rejected {rejected}, no ground {no_ground}, planes {planes}");
    assert!(rejected > 1000 && no_ground > 500, "the fuzzer should exercise both failure paths");
}

#[test]
fn degenerate_clouds_report_no_ground() {
    let params = GroundParams::for_camera_pitch(20.0);
    let empty = terrain_core::PointCloud::default();
    assert!(GroundPlane::fit(&empty, &params, None).is_err());
    assert!(GroundPlane::fit_ransac(&empty, &params, 100).is_err());
    // All points on one vertical wall: a plane, but not one the ground can be.
    let wall: Vec<_> = (0..2000)
        .map(|i| terrain_core::Point3f::new((i % 50) as f32 * 0.05, (i / 50) as f32 * 0.05 - 1.0, 3.0))
        .collect();
    let wall = terrain_core::PointCloud { points: wall, ..Default::default() };
    let err = GroundPlane::fit(&wall, &params, None).unwrap_err();
    assert!(err.to_string().starts_with("no ground found"), "{err}");
    // A single point, and two: nothing to fit.
    let few =
        terrain_core::PointCloud { points: vec![terrain_core::Point3f::new(0.0, 1.0, 2.0); 2], ..Default::default() };
    assert!(GroundPlane::fit(&few, &params, None).is_err());
}
