//! The message decoder (rosrust, patched: third_party/rosrust) checks what the wire claims
//! against the bytes it has: a length prefix that lies is an error, never an allocation of what
//! it claims, and no truncation or corruption of a real message panics.

use rosrust::RosMsg;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, Image, PointCloud2, PointField};
use terrain_ros::msgs::std_msgs::Header;

fn camera_info() -> CameraInfo {
    CameraInfo {
        header: Header { seq: 1, frame_id: "cam".into(), ..Default::default() },
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        D: vec![0.1, -0.2, 0.0, 0.0, 0.01],
        ..Default::default()
    }
}

fn put_u32(bytes: &mut [u8], at: usize, v: u32) {
    bytes[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn a_length_prefix_of_0xffffffff_is_an_error_not_an_abort() {
    // The finding of #17: `D`'s prefix set to 0xFFFFFFFF aborted the node on a 34 GB allocation.
    let mut wire = camera_info().encode_vec().unwrap();
    // frame length 4, header (seq 4, stamp 8, "cam" 4+3), height 4, width 4, "plumb_bob" 4+9.
    let d_at = 4 + (4 + 8 + 4 + 3) + 4 + 4 + (4 + 9);
    assert_eq!(&wire[d_at..d_at + 4], &5u32.to_le_bytes(), "D's prefix is where the layout says");
    put_u32(&mut wire, d_at, u32::MAX);
    let err = CameraInfo::decode_slice(&wire).unwrap_err().to_string();
    assert_eq!(err, "an array claims 4294967295 elements, more than the message holds");

    // The same through a string (frame_id) and a message array (PointCloud2's fields).
    let mut wire = camera_info().encode_vec().unwrap();
    put_u32(&mut wire, 4 + 4 + 8, u32::MAX);
    assert!(CameraInfo::decode_slice(&wire).unwrap_err().to_string().contains("claims 4294967295"));
    let cloud = PointCloud2 {
        header: Header { frame_id: "c".into(), ..Default::default() },
        height: 1,
        width: 1,
        fields: vec![PointField { name: "x".into(), offset: 0, datatype: 7, count: 1 }],
        point_step: 4,
        row_step: 4,
        data: vec![0; 4],
        ..Default::default()
    };
    let mut wire = cloud.encode_vec().unwrap();
    let fields_at = 4 + (4 + 8 + 4 + 1) + 4 + 4;
    assert_eq!(&wire[fields_at..fields_at + 4], &1u32.to_le_bytes());
    put_u32(&mut wire, fields_at, u32::MAX);
    assert!(PointCloud2::decode_slice(&wire).unwrap_err().to_string().contains("claims 4294967295"));
}

#[test]
fn every_truncation_and_many_corruptions_of_real_messages_decode_or_fail_cleanly() {
    let image = Image {
        header: Header { frame_id: "left".into(), ..Default::default() },
        height: 4,
        width: 4,
        encoding: "rgb8".into(),
        step: 12,
        data: (0..48).collect(),
        ..Default::default()
    };
    let wires = [camera_info().encode_vec().unwrap(), image.encode_vec().unwrap()];
    for wire in &wires {
        for len in 4..wire.len() {
            let cut = &wire[..len];
            assert!(
                CameraInfo::decode_slice(cut).is_err() || Image::decode_slice(cut).is_err(),
                "a message cut at {len} bytes must not decode as both"
            );
            let _ = CameraInfo::decode_slice(cut);
            let _ = Image::decode_slice(cut);
        }
        // Every 4-byte window set to large values: a prefix there claims more than is left.
        for at in 4..wire.len() - 4 {
            for v in [u32::MAX, 0x8000_0000, 0x0100_0000, wire.len() as u32] {
                let mut bad = wire.clone();
                put_u32(&mut bad, at, v);
                let _ = CameraInfo::decode_slice(&bad);
                let _ = Image::decode_slice(&bad);
            }
        }
    }
    // Cut anywhere, the camera info fails: each of its fields is needed.
    let wire = &wires[0];
    assert!((4..wire.len()).all(|len| CameraInfo::decode_slice(&wire[..len]).is_err()));
    assert_eq!(CameraInfo::decode_slice(wire).unwrap(), camera_info());
}
