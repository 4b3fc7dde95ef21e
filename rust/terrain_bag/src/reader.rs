//! Sequential reader for uncompressed v2.0 bags (what `rosbag record` writes by default).
//! Reads one chunk at a time, so multi-gigabyte recordings of point clouds stay out of memory.

use crate::record::*;
use crate::{BagError, Time};
use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

#[derive(Debug, Clone)]
pub struct Connection {
    pub id: u32,
    pub topic: String,
    pub msg_type: String,
    pub md5sum: String,
    pub message_definition: String,
}

#[derive(Debug, Clone)]
pub struct BagMessage {
    pub topic: String,
    pub msg_type: String,
    pub time: Time,
    /// The serialized ROS message.
    pub data: Vec<u8>,
}

pub struct BagReader {
    input: BufReader<File>,
    connections: HashMap<u32, Connection>,
    pending: VecDeque<BagMessage>,
    done: bool,
}

impl BagReader {
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let mut input = BufReader::with_capacity(1 << 20, File::open(path)?);
        let mut magic = vec![0u8; MAGIC.len()];
        input.read_exact(&mut magic)?;
        if magic != MAGIC {
            return Err(BagError::BadMagic(String::from_utf8_lossy(&magic).into_owned()));
        }
        Ok(BagReader { input, connections: HashMap::new(), pending: VecDeque::new(), done: false })
    }

    /// Connections seen so far (all of them once iteration has finished).
    pub fn connections(&self) -> impl Iterator<Item = &Connection> {
        self.connections.values()
    }

    fn read_record_bytes(&mut self) -> Result<Option<Vec<u8>>, BagError> {
        let mut len4 = [0u8; 4];
        match self.input.read_exact(&mut len4) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
            Err(e) => return Err(e.into()),
        }
        let header_len = u32::from_le_bytes(len4) as usize;
        let mut buf = Vec::with_capacity(8 + header_len);
        buf.extend_from_slice(&len4);
        buf.resize(4 + header_len + 4, 0);
        self.input.read_exact(&mut buf[4..])?;
        let data_len = read_u32(&buf, 4 + header_len)? as usize;
        let at = buf.len();
        buf.resize(at + data_len, 0);
        self.input.read_exact(&mut buf[at..])?;
        Ok(Some(buf))
    }

    fn add_connection(&mut self, rec: &RawRecord) -> Result<(), BagError> {
        let id = rec.u32_field("conn")?;
        let header = parse_fields(rec.data)?;
        let text = |k: &str| header.get(k).map(|v| String::from_utf8_lossy(v).into_owned()).unwrap_or_default();
        let topic =
            rec.fields.get("topic").map(|v| String::from_utf8_lossy(v).into_owned()).unwrap_or_else(|| text("topic"));
        self.connections.insert(
            id,
            Connection {
                id,
                topic,
                msg_type: text("type"),
                md5sum: text("md5sum"),
                message_definition: text("message_definition"),
            },
        );
        Ok(())
    }

    fn read_chunk(&mut self, rec: &RawRecord) -> Result<(), BagError> {
        let compression = rec.fields.get("compression").map(|v| String::from_utf8_lossy(v).into_owned());
        if compression.as_deref() != Some("none") {
            return Err(BagError::Compression(compression.unwrap_or_default()));
        }
        let mut buf = rec.data;
        while !buf.is_empty() {
            let inner = parse_record(buf)?;
            match inner.op()? {
                OP_CONNECTION => self.add_connection(&inner)?,
                OP_MSG_DATA => {
                    let conn = inner.u32_field("conn")?;
                    let c = self.connections.get(&conn).ok_or(BagError::UnknownConnection(conn))?;
                    let time = inner
                        .fields
                        .get("time")
                        .and_then(|t| Time::from_le_bytes(t))
                        .ok_or_else(|| BagError::Malformed("message without a time".into()))?;
                    self.pending.push_back(BagMessage {
                        topic: c.topic.clone(),
                        msg_type: c.msg_type.clone(),
                        time,
                        data: inner.data.to_vec(),
                    });
                }
                _ => {}
            }
            buf = &buf[inner.len..];
        }
        Ok(())
    }

    fn next_message(&mut self) -> Result<Option<BagMessage>, BagError> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Ok(Some(m));
            }
            if self.done {
                return Ok(None);
            }
            let Some(bytes) = self.read_record_bytes()? else {
                self.done = true;
                continue;
            };
            let rec = parse_record(&bytes)?;
            match rec.op()? {
                OP_CHUNK => self.read_chunk(&rec)?,
                OP_CONNECTION => self.add_connection(&rec)?,
                OP_BAG_HEADER | OP_INDEX_DATA | OP_CHUNK_INFO => {}
                op => return Err(BagError::Malformed(format!("unknown record op {op:#x}"))),
            }
        }
    }
}

impl Iterator for BagReader {
    type Item = Result<BagMessage, BagError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_message().transpose()
    }
}
