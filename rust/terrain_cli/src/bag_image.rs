//! A `sensor_msgs/Image` from a bag's message bytes (ROS serialisation: header, height, width,
//! encoding, is_bigendian, step, data), as interleaved RGB. Enough for learning from frames
//! without a ROS installation.

use anyhow::{bail, Result};
use terrain_train::distil::Frame;

struct Cursor<'a>(&'a [u8]);

impl Cursor<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8]> {
        if self.0.len() < n {
            bail!("truncated sensor_msgs/Image");
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Ok(a)
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn bytes(&mut self) -> Result<&[u8]> {
        let n = self.u32()? as usize;
        self.take(n)
    }
}

pub fn decode(msg: &[u8]) -> Result<Frame> {
    let mut c = Cursor(msg);
    c.take(12)?; // seq, stamp
    c.bytes()?; // frame_id
    let (height, width) = (c.u32()? as usize, c.u32()? as usize);
    let encoding = String::from_utf8_lossy(c.bytes()?).into_owned();
    c.take(1)?; // is_bigendian
    let step = c.u32()? as usize;
    let data = c.bytes()?;
    let rgb = terrain_core::raster::rgb_from_pixels(&encoding, width, height, step, data)?;
    Ok(Frame { rgb, width, height })
}
