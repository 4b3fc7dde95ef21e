//! Bag records: `header_len, header fields (len, name=value)..., data_len, data`.

use crate::BagError;
use std::collections::HashMap;

pub(crate) const OP_MSG_DATA: u8 = 0x02;
pub(crate) const OP_BAG_HEADER: u8 = 0x03;
pub(crate) const OP_INDEX_DATA: u8 = 0x04;
pub(crate) const OP_CHUNK: u8 = 0x05;
pub(crate) const OP_CHUNK_INFO: u8 = 0x06;
pub(crate) const OP_CONNECTION: u8 = 0x07;

pub(crate) const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Header fields in the order given (ROS readers don't care about order, humans reading hexdumps do).
#[derive(Default)]
pub(crate) struct Fields(pub Vec<(&'static str, Vec<u8>)>);

impl Fields {
    pub fn with(mut self, name: &'static str, value: impl Into<Vec<u8>>) -> Self {
        self.0.push((name, value.into()));
        self
    }
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for (name, value) in &self.0 {
            let len = (name.len() + 1 + value.len()) as u32;
            out.extend_from_slice(&len.to_le_bytes());
            out.extend_from_slice(name.as_bytes());
            out.push(b'=');
            out.extend_from_slice(value);
        }
        out
    }
}

pub(crate) fn encode_record(fields: &Fields, data: &[u8]) -> Vec<u8> {
    let header = fields.encode();
    let mut out = Vec::with_capacity(8 + header.len() + data.len());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out
}

/// Parses `name=value` fields (a record header, or a connection header inside a record's data).
pub(crate) fn parse_fields(mut buf: &[u8]) -> Result<HashMap<String, Vec<u8>>, BagError> {
    let mut map = HashMap::new();
    while !buf.is_empty() {
        let len = read_u32(buf, 0)? as usize;
        let field =
            buf.get(4..4 + len).ok_or_else(|| BagError::Malformed("header field runs past its header".into()))?;
        let eq = field
            .iter()
            .position(|&b| b == b'=')
            .ok_or_else(|| BagError::Malformed("header field without '='".into()))?;
        map.insert(String::from_utf8_lossy(&field[..eq]).into_owned(), field[eq + 1..].to_vec());
        buf = &buf[4 + len..];
    }
    Ok(map)
}

pub(crate) fn read_u32(buf: &[u8], at: usize) -> Result<u32, BagError> {
    buf.get(at..at + 4)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
        .ok_or_else(|| BagError::Malformed(format!("truncated at byte {at}")))
}

/// One record split into its header fields and data, borrowed from a buffer.
pub(crate) struct RawRecord<'a> {
    pub fields: HashMap<String, Vec<u8>>,
    pub data: &'a [u8],
    /// Bytes the record occupies, so the caller can step to the next one.
    pub len: usize,
}

impl RawRecord<'_> {
    pub fn op(&self) -> Result<u8, BagError> {
        match self.fields.get("op").map(|v| v.as_slice()) {
            Some([op]) => Ok(*op),
            _ => Err(BagError::Malformed("record without a one-byte op".into())),
        }
    }
    pub fn u32_field(&self, name: &str) -> Result<u32, BagError> {
        match self.fields.get(name) {
            Some(v) if v.len() == 4 => Ok(u32::from_le_bytes(v[..].try_into().unwrap())),
            _ => Err(BagError::Malformed(format!("record field {name:?} missing or not a u32"))),
        }
    }
}

pub(crate) fn parse_record(buf: &[u8]) -> Result<RawRecord<'_>, BagError> {
    let header_len = read_u32(buf, 0)? as usize;
    let header = buf.get(4..4 + header_len).ok_or_else(|| BagError::Malformed("record header truncated".into()))?;
    let data_len = read_u32(buf, 4 + header_len)? as usize;
    let start = 8 + header_len;
    let data = buf.get(start..start + data_len).ok_or_else(|| BagError::Malformed("record data truncated".into()))?;
    Ok(RawRecord { fields: parse_fields(header)?, data, len: start + data_len })
}
