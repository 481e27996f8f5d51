//! The reader: a recording read back, whole or only its signals.

use super::{proto, topics, Track, PACKAGE, SCHEMA_VERSION};
use crate::error::Error;
use prost::Message as _;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A recording read back.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The file.
    pub path: PathBuf,
    /// `/scene`.
    pub scene: Option<proto::Scene>,
    /// `/packing`.
    pub packing: Option<proto::Packing>,
    /// `/modes`.
    pub modes: Option<proto::Modes>,
    /// `/evaluation`.
    pub evaluation: Option<proto::Evaluation>,
    /// `/case/<label>/frames`, by case label, in file order.
    pub frames: BTreeMap<String, Vec<proto::Frame>>,
    /// `/case/<label>/drive`, by case label (kept by [`Recording::read`],
    /// not by [`Recording::read_signals`]).
    pub drives: BTreeMap<String, Vec<proto::Drive>>,
    /// Each input's prescribed coordinate, one per drive message, by case
    /// label and input (always read).
    pub inputs: BTreeMap<String, Vec<Vec<f64>>>,
    /// Each input's drive amplitude, by case label (from the case's first
    /// drive message).
    pub amplitudes: BTreeMap<String, Vec<f64>>,
    /// The output particle's coordinate along the drive direction, by case
    /// label, one per frame (always read, also when `frames` is skipped).
    pub outputs: BTreeMap<String, Vec<f64>>,
    /// Messages read.
    pub messages: usize,
}

fn decode<M: prost::Message + Default>(path: &Path, topic: &str, n: usize, data: &[u8]) -> Result<M, Error> {
    M::decode(data).map_err(|e| undecodable(path, topic, n, e))
}

fn undecodable(path: &Path, topic: &str, n: usize, e: prost::DecodeError) -> Error {
    Error::Invalid(format!("{}: message {n} on {topic} does not decode: {e}", path.display()))
}

impl Recording {
    /// The frames of case `label` whose step is a multiple of `every`, as drawn.
    pub fn track(&self, label: &str, particles: usize, every: u64) -> Option<Track> {
        let keep = |s: u64| s.is_multiple_of(every.max(1));
        let frames = self.frames.get(label)?;
        let mut t = Track::new(particles);
        for f in frames.iter().filter(|f| keep(f.step)) {
            t.push(f.step, f.time, &f.x, &f.y);
        }
        Some(t)
    }

    /// Read a recording, failing with a message that names the file and
    /// what is broken if it is truncated, corrupt or not a grainlogic file.
    pub fn read(path: &Path) -> Result<Recording, Error> {
        Recording::read_as(path, true)
    }

    /// As [`Recording::read`], keeping of the frames only the output's
    /// coordinate ([`Recording::outputs`]): what the analyser needs, read
    /// without decoding every position.
    pub fn read_signals(path: &Path) -> Result<Recording, Error> {
        Recording::read_as(path, false)
    }

    fn read_as(path: &Path, frames: bool) -> Result<Recording, Error> {
        let (rec, problem) = Recording::read_lenient_as(path, frames)?;
        if let Some(p) = problem {
            return Err(Error::Invalid(p));
        }
        Ok(rec)
    }

    /// Read as much of a recording as is intact: the messages before any
    /// damage, and a description of the damage if there is one.
    pub fn read_lenient(path: &Path) -> Result<(Recording, Option<String>), Error> {
        Recording::read_lenient_as(path, true)
    }

    fn read_lenient_as(path: &Path, keep_frames: bool) -> Result<(Recording, Option<String>), Error> {
        let io = |e| Error::Io { path: path.display().to_string(), source: e };
        let file = crate::io::FileBytes::open(path).map_err(io)?;
        let data = file.bytes();
        if data.get(..8) != Some(mcap::MAGIC) {
            return Err(Error::Invalid(format!("{}: not an MCAP file (no MCAP magic at the start)", path.display())));
        }
        // Records are decoded in place; only a chunk's records are inflated,
        // into one buffer that is reused.
        let mut reading = Reading::new(path, keep_frames);
        let mut inflated = Vec::new();
        let mut unzstd = zstd::bulk::Decompressor::new().map_err(io)?;
        let (mut offset, mut complete, mut damage) = (8usize, false, None);
        loop {
            let Some(head) = data.get(offset..offset + 9) else {
                damage = Some("the file ends before its footer".to_string());
                break;
            };
            let op = head[0];
            let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
            offset += 9;
            let Some(body) = usize::try_from(len).ok().and_then(|len| data.get(offset..offset.checked_add(len)?))
            else {
                damage = Some(format!("a record at byte {} runs past the end of the file", offset - 9));
                break;
            };
            offset += body.len();
            use mcap::records::op;
            let step = match op {
                // A chunk of trajectories alone is not needed for the
                // signals when the drive messages carry the output: its
                // message indexes, which follow it, say which channels it
                // holds. It is then not decompressed (nor its CRC checked).
                op::CHUNK if reading.skips(&indexed_channels(&data[offset..])) => Ok(()),
                op::CHUNK => match chunk_records(body, &mut unzstd, &mut inflated) {
                    Ok(()) => reading.chunk(&inflated),
                    Err(e) => Err(ReadStop::Damage(e)),
                },
                op::MESSAGE if body.len() >= 22 => reading.message(u16::from_le_bytes([body[0], body[1]]), &body[22..]),
                op::SCHEMA | op::CHANNEL => match mcap::read::parse_record(op, body) {
                    Ok(r) => reading.record(&r),
                    Err(e) => Err(ReadStop::Damage(e.to_string())),
                },
                op::FOOTER => {
                    complete = data.get(offset..) == Some(mcap::MAGIC);
                    break;
                }
                // Indexes, statistics and the rest: what they say is in the records read.
                _ => Ok(()),
            };
            match step {
                Ok(()) => {}
                Err(ReadStop::Damage(e)) => {
                    damage = Some(e);
                    break;
                }
                Err(ReadStop::Fatal(e)) => return Err(e),
            }
        }
        let mut rec = reading.finish();
        let mut problem = damage
            .map(|e| format!("{}: truncated or corrupt after {} intact messages: {e}", path.display(), rec.messages));
        if rec.scene.is_none() {
            return Err(Error::Invalid(format!(
                "{}: not a grainlogic recording (no {} channel){}",
                path.display(),
                topics::SCENE,
                problem.map(|p| format!("; also {p}")).unwrap_or_default()
            )));
        }
        if problem.is_none() && !complete {
            problem = Some(format!("{}: truncated: the file does not end with the MCAP magic", path.display()));
        }
        if problem.is_none() && rec.evaluation.is_none() {
            problem = Some(format!("{}: incomplete: no {} message", path.display(), topics::EVALUATION));
        }
        if let (Some(s), None) = (&rec.scene, &problem) {
            if s.schema_version > SCHEMA_VERSION {
                problem = Some(format!(
                    "{}: written with schema version {} by grainlogic {}; this build reads up to {SCHEMA_VERSION}",
                    path.display(),
                    s.schema_version,
                    s.tool_version
                ));
            }
        }
        for frames in rec.frames.values_mut() {
            frames.sort_by_key(|f| f.step);
        }
        for d in rec.drives.values_mut() {
            d.sort_by_key(|f| f.step);
        }
        Ok((rec, problem))
    }
}

/// The records of a Chunk record's body, decompressed into `out` and
/// checked against the chunk's CRC.
fn chunk_records(body: &[u8], unzstd: &mut zstd::bulk::Decompressor, out: &mut Vec<u8>) -> Result<(), String> {
    // message start and end time (u64 each), uncompressed size (u64) and CRC
    // (u32), compression (string), compressed size (u64), records
    let short = || "a chunk's header is cut short".to_string();
    let u64_at = |i: usize| body.get(i..i + 8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    let size = u64_at(16).ok_or_else(short)?;
    let crc = u32::from_le_bytes(body.get(24..28).ok_or_else(short)?.try_into().expect("4 bytes"));
    let name_len = u32::from_le_bytes(body.get(28..32).ok_or_else(short)?.try_into().expect("4 bytes")) as usize;
    let name = body.get(32..32 + name_len).ok_or_else(short)?;
    let stored = u64_at(32 + name_len).ok_or_else(short)?;
    let data = usize::try_from(stored)
        .ok()
        .and_then(|n| body.get(40 + name_len..40 + name_len + n))
        .ok_or_else(|| "a chunk's records run past its end".to_string())?;
    let size = usize::try_from(size).map_err(|_| "a chunk's size does not fit in memory".to_string())?;
    out.clear();
    match name {
        b"" => out.extend_from_slice(data),
        b"zstd" => {
            out.reserve(size);
            unzstd.decompress_to_buffer(data, out).map_err(|e| format!("a zstd chunk does not decompress: {e}"))?;
        }
        other => {
            return Err(format!(
                "a chunk uses compression {:?}, which this build does not read",
                String::from_utf8_lossy(other)
            ))
        }
    }
    if out.len() != size {
        return Err(format!("a chunk holds {} bytes, its header says {size}", out.len()));
    }
    if crc != 0 && crc32fast::hash(out) != crc {
        return Err("a chunk's CRC does not match its contents".into());
    }
    Ok(())
}

/// The channels of the Message Index records at the start of `b` (those
/// that follow a chunk and list its messages by channel).
fn indexed_channels(mut b: &[u8]) -> Vec<u16> {
    let mut channels = Vec::new();
    while let (Some(&op), Some(len)) = (b.first(), b.get(1..9)) {
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes"));
        let Some(body) = usize::try_from(len).ok().and_then(|len| b.get(9..9usize.checked_add(len)?)) else { break };
        if op != mcap::records::op::MESSAGE_INDEX || body.len() < 2 {
            break;
        }
        channels.push(u16::from_le_bytes([body[0], body[1]]));
        b = &b[9 + body.len()..];
    }
    channels
}

/// Why reading stopped early.
enum ReadStop {
    /// The file is damaged here; what came before stays.
    Damage(String),
    /// The file is not a grainlogic recording at all.
    Fatal(Error),
}

impl From<String> for ReadStop {
    fn from(e: String) -> Self {
        ReadStop::Damage(e)
    }
}

/// What a channel carries, resolved once per channel.
#[derive(Clone, Copy)]
enum Role {
    Scene,
    Packing,
    Modes,
    Evaluation,
    /// Frames of the case `labels[i]`.
    Frames(usize),
    /// Drive of the case `labels[i]`.
    Drive(usize),
    Other,
}

/// The state of reading one recording's messages in file order.
struct Reading<'p> {
    path: &'p Path,
    keep_frames: bool,
    rec: Recording,
    schemas: BTreeMap<u16, String>,
    /// Each channel's role, by channel id.
    roles: Vec<Option<Role>>,
    labels: Vec<String>,
    /// The signals of the case `labels[i]`, by label index.
    cases: Vec<CaseSignals>,
    drive: proto::Drive,
    /// Frames that arrive before the packing (which names the output) are decoded whole.
    pending: BTreeMap<String, Vec<proto::Frame>>,
}

impl<'p> Reading<'p> {
    fn new(path: &'p Path, keep_frames: bool) -> Self {
        Reading {
            path,
            keep_frames,
            rec: Recording { path: path.to_path_buf(), ..Recording::default() },
            schemas: BTreeMap::new(),
            roles: Vec::new(),
            labels: Vec::new(),
            cases: Vec::new(),
            drive: proto::Drive::default(),
            pending: BTreeMap::new(),
        }
    }

    /// Whether a chunk holding messages of `channels` can be left unread:
    /// only the signals are read, and the chunk holds nothing but frames of
    /// cases whose drive messages carry the output.
    fn skips(&self, channels: &[u16]) -> bool {
        !self.keep_frames
            && !channels.is_empty()
            && channels.iter().all(|&c| match self.roles.get(usize::from(c)) {
                Some(Some(Role::Frames(i))) => self.cases[*i].output_from_drive,
                _ => false,
            })
    }

    fn label(&mut self, label: &str) -> usize {
        match self.labels.iter().position(|l| l == label) {
            Some(i) => i,
            None => {
                self.labels.push(label.to_string());
                self.cases.push(CaseSignals::default());
                self.labels.len() - 1
            }
        }
    }

    fn record(&mut self, r: &mcap::records::Record) -> Result<(), ReadStop> {
        match r {
            mcap::records::Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name.clone());
            }
            mcap::records::Record::Channel(c) => {
                let role = match c.topic.as_str() {
                    topics::SCENE => Role::Scene,
                    topics::PACKING => Role::Packing,
                    topics::MODES => Role::Modes,
                    topics::EVALUATION => Role::Evaluation,
                    t => match t.split('/').collect::<Vec<_>>().as_slice() {
                        ["", "case", label, "frames"] => Role::Frames(self.label(label)),
                        ["", "case", label, "drive"] => Role::Drive(self.label(label)),
                        _ => Role::Other,
                    },
                };
                let id = usize::from(c.id);
                if self.roles.len() <= id {
                    self.roles.resize(id + 1, None);
                }
                self.roles[id] = Some(role);
                if let Some(name) = self.schemas.get(&c.schema_id) {
                    if !name.starts_with(PACKAGE) && self.rec.scene.is_none() {
                        return Err(ReadStop::Fatal(Error::Invalid(format!(
                            "{}: not a grainlogic recording (channel {} has schema {name:?}, expected {PACKAGE}.*)",
                            self.path.display(),
                            c.topic
                        ))));
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The records of a decompressed chunk.
    fn chunk(&mut self, mut b: &[u8]) -> Result<(), ReadStop> {
        while !b.is_empty() {
            if b.len() < 9 {
                return Err("a chunk ends inside a record".to_string().into());
            }
            let op = b[0];
            let len = u64::from_le_bytes(b[1..9].try_into().expect("8 bytes"));
            let body = usize::try_from(len)
                .ok()
                .and_then(|len| b.get(9..9 + len))
                .ok_or_else(|| "a record runs past the end of its chunk".to_string())?;
            b = &b[9 + body.len()..];
            if op == mcap::records::op::MESSAGE {
                // channel id (u16), sequence (u32), log and publish time (u64 each), data
                if body.len() < 22 {
                    return Err("a message record is too short".to_string().into());
                }
                let channel = u16::from_le_bytes([body[0], body[1]]);
                self.message(channel, &body[22..])?;
            } else {
                let r = mcap::read::parse_record(op, body).map_err(|e| e.to_string())?;
                self.record(&r)?;
            }
        }
        Ok(())
    }

    fn message(&mut self, channel: u16, data: &[u8]) -> Result<(), ReadStop> {
        let Some(&Some(role)) = self.roles.get(usize::from(channel)) else {
            return Err(format!("message {} names an unknown channel {channel}", self.rec.messages + 1).into());
        };
        self.rec.messages += 1;
        let (path, n, rec) = (self.path, self.rec.messages, &mut self.rec);
        let fatal = ReadStop::Fatal;
        match role {
            Role::Scene => rec.scene = Some(decode(path, topics::SCENE, n, data).map_err(fatal)?),
            Role::Packing => rec.packing = Some(decode(path, topics::PACKING, n, data).map_err(fatal)?),
            Role::Modes => rec.modes = Some(decode(path, topics::MODES, n, data).map_err(fatal)?),
            Role::Evaluation => rec.evaluation = Some(decode(path, topics::EVALUATION, n, data).map_err(fatal)?),
            Role::Frames(i) if !self.keep_frames && self.cases[i].output_from_drive => {}
            Role::Frames(i) => {
                let label = &self.labels[i];
                let port = rec.packing.as_ref().map(|p| (p.output as usize, p.direction == "y"));
                let decoded =
                    || proto::Frame::decode(data).map_err(|e| fatal(undecodable(path, &topics::frames(label), n, e)));
                match (self.keep_frames, port) {
                    (false, Some((out, along_y))) => {
                        let v = match frame_coordinate(data, out, along_y) {
                            Some(v) => v,
                            None => {
                                let f = decoded()?;
                                let s = if along_y { &f.y } else { &f.x };
                                s.get(out).copied().unwrap_or(f64::NAN)
                            }
                        };
                        self.cases[i].outputs.push(v);
                    }
                    (true, _) => {
                        let f = decoded()?;
                        rec.frames.entry(label.clone()).or_default().push(f);
                    }
                    (false, None) => {
                        let f = decoded()?;
                        self.pending.entry(label.clone()).or_default().push(f);
                    }
                }
            }
            Role::Drive(i) => {
                let case = &mut self.cases[i];
                // After a case's first drive message, the signals are read
                // without decoding the message (unless drives are kept whole).
                if !self.keep_frames && case.amplitudes.is_some() {
                    if let Some((p, out)) = drive_signals(data).filter(|(p, _)| p.len() == 8 * case.inputs.len()) {
                        case.push_drive(
                            p.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
                            out,
                        );
                        return Ok(());
                    }
                }
                // Decoded into one reused message: no allocation per step.
                let d = &mut self.drive;
                d.clear();
                d.merge(data).map_err(|e| fatal(undecodable(path, &topics::drive(&self.labels[i]), n, e)))?;
                if case.amplitudes.is_none() {
                    case.inputs = vec![Vec::new(); d.position.len()];
                    case.amplitudes = Some(d.amplitude.clone());
                    // Files that carry the output in the drive messages give
                    // it there; the frames are then not needed for it.
                    if d.output.is_some() && !case.output_from_drive {
                        case.output_from_drive = true;
                        case.outputs.clear();
                    }
                }
                case.push_drive(d.position.iter().copied(), d.output);
                if self.keep_frames {
                    rec.drives.entry(self.labels[i].clone()).or_default().push(d.clone());
                }
            }
            Role::Other => {}
        }
        Ok(())
    }

    /// The recording read, with each case's output coordinate.
    fn finish(mut self) -> Recording {
        let mut rec = self.rec;
        for (label, case) in self.labels.iter().zip(std::mem::take(&mut self.cases)) {
            if let Some(a) = case.amplitudes {
                rec.inputs.insert(label.clone(), case.inputs);
                rec.amplitudes.insert(label.clone(), a);
            }
            if !case.outputs.is_empty() {
                rec.outputs.insert(label.clone(), case.outputs);
            }
        }
        if let Some(p) = &rec.packing {
            let (out, along_y) = (p.output as usize, p.direction == "y");
            let coordinate =
                |f: &proto::Frame| (if along_y { &f.y } else { &f.x }).get(out).copied().unwrap_or(f64::NAN);
            for (label, frames) in std::mem::take(&mut self.pending).iter().chain(rec.frames.iter()) {
                if !rec.outputs.contains_key(label) || self.keep_frames {
                    rec.outputs.insert(label.clone(), frames.iter().map(coordinate).collect());
                }
            }
        }
        rec
    }
}

/// What is read of a case's frames and drive messages, in file order.
#[derive(Default)]
struct CaseSignals {
    /// The output coordinate, one per frame.
    outputs: Vec<f64>,
    /// Each input's prescribed coordinate, one per drive message.
    inputs: Vec<Vec<f64>>,
    /// The input amplitudes, from the first drive message (`None` before it).
    amplitudes: Option<Vec<f64>>,
    /// Whether the drive messages carry the output (then `outputs` comes
    /// from them and the frames are not read for it).
    output_from_drive: bool,
}

impl CaseSignals {
    /// Add one drive message: each input's position (NaN for one the
    /// message lacks) and, if the drive messages carry it, the output.
    fn push_drive(&mut self, mut positions: impl Iterator<Item = f64>, output: Option<f64>) {
        for s in &mut self.inputs {
            s.push(positions.next().unwrap_or(f64::NAN));
        }
        if self.output_from_drive {
            self.outputs.push(output.unwrap_or(f64::NAN));
        }
    }
}

/// The coordinate of particle `i` in an encoded `Frame` (packed `x` is field
/// 3, packed `y` field 4), read without decoding the message; `None` when the
/// encoding is not the packed one (then the message is decoded whole).
fn frame_coordinate(b: &[u8], i: usize, along_y: bool) -> Option<f64> {
    let bytes = packed_field(b, if along_y { 4 } else { 3 })?.get(8 * i..8 * i + 8)?;
    Some(f64::from_le_bytes(bytes.try_into().ok()?))
}

/// The bytes of the first length-delimited field `want` of an encoded
/// protobuf message (a packed repeated field's values), found by skipping
/// the other fields; `None` if it is absent or the encoding is not
/// understood.
fn packed_field(b: &[u8], want: u64) -> Option<&[u8]> {
    for f in fields(b) {
        let (field, wire, payload) = f?;
        if field == want && wire == 2 {
            return Some(payload);
        }
    }
    None
}

/// A `Drive` message's packed `position` (field 4) and its `output`
/// (field 6, a double), read without decoding the message; `None` when
/// the encoding is not understood.
fn drive_signals(b: &[u8]) -> Option<(&[u8], Option<f64>)> {
    let (mut position, mut output) = (None, None);
    for f in fields(b) {
        match f? {
            (4, 2, p) if position.is_none() => position = Some(p),
            (6, 1, v) => output = Some(f64::from_le_bytes(v.try_into().ok()?)),
            _ => {}
        }
    }
    Some((position.unwrap_or_default(), output))
}

/// The fields of an encoded protobuf message in order, as (field number,
/// wire type, payload); an item is `None` where the encoding is not
/// understood (and iteration then ends).
fn fields(mut b: &[u8]) -> impl Iterator<Item = Option<(u64, u64, &[u8])>> {
    fn varint(b: &mut &[u8]) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&byte, rest) = b.split_first()?;
            *b = rest;
            v |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return Some(v);
            }
        }
        None
    }
    let mut broken = false;
    std::iter::from_fn(move || {
        if b.is_empty() || broken {
            return None;
        }
        let item = (|| {
            let key = varint(&mut b)?;
            let (field, wire) = (key >> 3, key & 7);
            let len = match wire {
                0 => {
                    let start = b;
                    varint(&mut b)?;
                    return Some((field, wire, &start[..start.len() - b.len()]));
                }
                1 => 8,
                2 => usize::try_from(varint(&mut b)?).ok()?,
                5 => 4,
                _ => return None,
            };
            let payload = b.get(..len)?;
            b = &b[len..];
            Some((field, wire, payload))
        })();
        broken = item.is_none();
        Some(item)
    })
}
