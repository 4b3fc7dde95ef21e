//! Streaming bag writer: uncompressed chunks, per-chunk index records, and the connection and
//! chunk-info index at the end, so `rosbag info` / `rosbag play` need no `rosbag reindex`.
//! The bag is written to `<path>.partial` and renamed into place by [`BagWriter::finish`], so a
//! crash never leaves a truncated bag under the final name.

use crate::record::*;
use crate::{BagError, MsgSpec, Time};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Chunks close once they hold this many bytes (rosbag's own default is 768 KiB).
const DEFAULT_CHUNK_BYTES: usize = 4 << 20;
/// The bag header record is padded to this size so it can be rewritten in place.
const BAG_HEADER_LEN: usize = 4096;

struct ConnectionOut {
    topic: String,
    header: Vec<u8>,
}

struct ChunkInfo {
    pos: u64,
    start: Time,
    end: Time,
    counts: BTreeMap<u32, u32>,
}

pub struct BagWriter {
    file: BufWriter<File>,
    partial_path: PathBuf,
    final_path: PathBuf,
    pos: u64,
    connections: Vec<ConnectionOut>,
    connection_written: Vec<bool>,
    chunk: Vec<u8>,
    chunk_index: BTreeMap<u32, Vec<(Time, u32)>>,
    chunk_span: Option<(Time, Time)>,
    chunks: Vec<ChunkInfo>,
    chunk_bytes: usize,
}

impl BagWriter {
    pub fn create(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let final_path = path.as_ref().to_path_buf();
        let mut partial = final_path.clone().into_os_string();
        partial.push(".partial");
        let partial_path = PathBuf::from(partial);
        let file = BufWriter::with_capacity(1 << 20, File::create(&partial_path)?);
        let mut w = BagWriter {
            file,
            partial_path,
            final_path,
            pos: 0,
            connections: Vec::new(),
            connection_written: Vec::new(),
            chunk: Vec::new(),
            chunk_index: BTreeMap::new(),
            chunk_span: None,
            chunks: Vec::new(),
            chunk_bytes: DEFAULT_CHUNK_BYTES,
        };
        w.write_raw(MAGIC)?;
        let header = w.bag_header(0)?;
        w.write_raw(&header)?;
        Ok(w)
    }

    /// Registers a topic with its message type; returns the connection id to write with.
    pub fn add_connection(&mut self, topic: &str, spec: &MsgSpec, latching: bool) -> u32 {
        let mut fields = Fields::default()
            .with("topic", topic)
            .with("type", spec.name())
            .with("md5sum", spec.md5sum())
            .with("message_definition", spec.full_definition())
            .with("callerid", "/terrain_sim");
        if latching {
            fields = fields.with("latching", "1");
        }
        self.connections.push(ConnectionOut { topic: topic.to_string(), header: fields.encode() });
        self.connection_written.push(false);
        (self.connections.len() - 1) as u32
    }

    /// Appends one serialized message. Times must not go backwards within a connection.
    pub fn write(&mut self, conn: u32, time: Time, data: &[u8]) -> Result<(), BagError> {
        let c = conn as usize;
        if c >= self.connections.len() {
            return Err(BagError::UnknownConnection(conn));
        }
        if !self.connection_written[c] {
            let rec = self.connection_record(conn);
            self.chunk.extend_from_slice(&rec);
            self.connection_written[c] = true;
        }
        let offset = self.chunk.len() as u32;
        let fields = Fields::default()
            .with("op", [OP_MSG_DATA])
            .with("conn", conn.to_le_bytes())
            .with("time", time.to_le_bytes());
        self.chunk.extend_from_slice(&encode_record(&fields, data));
        self.chunk_index.entry(conn).or_default().push((time, offset));
        self.chunk_span = Some(match self.chunk_span {
            None => (time, time),
            Some((a, b)) => (a.min(time), b.max(time)),
        });
        if self.chunk.len() >= self.chunk_bytes {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Writes the index, rewrites the bag header and renames the bag into place.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        self.close_chunk()?;
        let index_pos = self.pos;
        for conn in 0..self.connections.len() as u32 {
            let rec = self.connection_record(conn);
            self.write_raw(&rec)?;
        }
        let mut index = Vec::new();
        for info in &self.chunks {
            let fields = Fields::default()
                .with("op", [OP_CHUNK_INFO])
                .with("ver", 1u32.to_le_bytes())
                .with("chunk_pos", info.pos.to_le_bytes())
                .with("start_time", info.start.to_le_bytes())
                .with("end_time", info.end.to_le_bytes())
                .with("count", (info.counts.len() as u32).to_le_bytes());
            let mut data = Vec::new();
            for (conn, count) in &info.counts {
                data.extend_from_slice(&conn.to_le_bytes());
                data.extend_from_slice(&count.to_le_bytes());
            }
            index.extend_from_slice(&encode_record(&fields, &data));
        }
        self.write_raw(&index)?;
        let header = self.bag_header(index_pos)?;
        self.file.seek(SeekFrom::Start(MAGIC.len() as u64))?;
        self.file.write_all(&header)?;
        self.file.flush()?;
        self.file.get_ref().sync_all()?;
        std::fs::rename(&self.partial_path, &self.final_path)?;
        Ok(self.final_path.clone())
    }

    fn connection_record(&self, conn: u32) -> Vec<u8> {
        let c = &self.connections[conn as usize];
        let fields = Fields::default()
            .with("op", [OP_CONNECTION])
            .with("conn", conn.to_le_bytes())
            .with("topic", c.topic.as_str());
        encode_record(&fields, &c.header)
    }

    fn close_chunk(&mut self) -> Result<(), BagError> {
        let Some((start, end)) = self.chunk_span.take() else {
            return Ok(());
        };
        let chunk_pos = self.pos;
        let fields = Fields::default()
            .with("op", [OP_CHUNK])
            .with("compression", "none")
            .with("size", (self.chunk.len() as u32).to_le_bytes());
        let rec = encode_record(&fields, &self.chunk);
        self.write_raw(&rec)?;
        self.chunk.clear();
        let mut counts = BTreeMap::new();
        for (conn, entries) in std::mem::take(&mut self.chunk_index) {
            let fields = Fields::default()
                .with("op", [OP_INDEX_DATA])
                .with("ver", 1u32.to_le_bytes())
                .with("conn", conn.to_le_bytes())
                .with("count", (entries.len() as u32).to_le_bytes());
            let mut data = Vec::with_capacity(entries.len() * 12);
            for (t, off) in &entries {
                data.extend_from_slice(&t.to_le_bytes());
                data.extend_from_slice(&off.to_le_bytes());
            }
            self.write_raw(&encode_record(&fields, &data))?;
            counts.insert(conn, entries.len() as u32);
        }
        self.chunks.push(ChunkInfo { pos: chunk_pos, start, end, counts });
        Ok(())
    }

    fn bag_header(&self, index_pos: u64) -> Result<Vec<u8>, BagError> {
        let fields = Fields::default()
            .with("op", [OP_BAG_HEADER])
            .with("index_pos", index_pos.to_le_bytes())
            .with("conn_count", (self.connections.len() as u32).to_le_bytes())
            .with("chunk_count", (self.chunks.len() as u32).to_le_bytes());
        let header_len = fields.encode().len();
        let pad = BAG_HEADER_LEN
            .checked_sub(8 + header_len)
            .ok_or_else(|| BagError::Malformed("bag header too long".into()))?;
        Ok(encode_record(&fields, &vec![b' '; pad]))
    }

    fn write_raw(&mut self, bytes: &[u8]) -> Result<(), BagError> {
        self.file.write_all(bytes)?;
        self.pos += bytes.len() as u64;
        Ok(())
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        // finish() renamed the file away; anything left here is an abandoned partial bag.
        let _ = std::fs::remove_file(&self.partial_path);
    }
}
