//! The reader: a recording read back, whole or only its signals, with the
//! mcap crate's readers. The file is read, not mapped; every record and
//! decompressed chunk is bounded ([`RECORD_LIMIT`]) and every chunk's CRC
//! checked before its records are read.

use super::{proto, topics, Track, PACKAGE, SCHEMA_VERSION};
use crate::error::{Error, RecordingProblem};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use prost::Message as _;
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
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
    /// The further outputs' coordinates (`Packing.more_outputs`), by case
    /// label and output, one per drive message (always read).
    pub more_outputs: BTreeMap<String, Vec<Vec<f64>>>,
    /// `/case/<label>/orbit`, by case label, in file order: a steady
    /// evaluation's solves (always read).
    pub orbits: BTreeMap<String, Vec<proto::Orbit>>,
    /// Messages read.
    pub messages: usize,
}

fn decode<M: prost::Message + Default>(path: &Path, topic: &str, n: usize, data: &[u8]) -> Result<M, Error> {
    M::decode(data).map_err(|e| undecodable(path, topic, n, e))
}

fn undecodable(path: &Path, topic: &str, n: usize, e: prost::DecodeError) -> Error {
    Error::Recording {
        path: path.display().to_string(),
        problem: RecordingProblem::Undecodable { message: n, topic: topic.to_string(), cause: e },
    }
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
        match problem {
            Some(p) => Err(p),
            None => Ok(rec),
        }
    }

    /// Read as much of a recording as is intact: the messages before any
    /// damage, and the damage (an [`Error::Recording`]) if there is one.
    pub fn read_lenient(path: &Path) -> Result<(Recording, Option<Error>), Error> {
        Recording::read_lenient_as(path, true)
    }

    fn read_lenient_as(path: &Path, keep_frames: bool) -> Result<(Recording, Option<Error>), Error> {
        let fail = |problem| Error::Recording { path: path.display().to_string(), problem };
        let io = |e| Error::Io { path: path.display().to_string(), source: e };
        // Not a regular file (a folder, a FIFO that would block the open):
        // not a recording.
        if !std::fs::metadata(path).map_err(io)?.is_file() {
            return Err(fail(RecordingProblem::NotMcap));
        }
        let mut file = std::fs::File::open(path).map_err(io)?;
        let size = file.metadata().map_err(io)?.len();
        Recording::read_source(&mut file, size, path, keep_frames)
    }

    /// Read a recording held in memory, as [`Recording::read_lenient`]
    /// reads a file (`signals_only` as [`Recording::read_signals`]);
    /// `name` stands for the file in errors. For recordings that are not
    /// files, and for fuzzing the reader.
    pub fn from_bytes(bytes: &[u8], name: &Path, signals_only: bool) -> Result<(Recording, Option<Error>), Error> {
        Recording::read_source(&mut std::io::Cursor::new(bytes), bytes.len() as u64, name, !signals_only)
    }

    fn read_source(
        file: &mut (impl Read + Seek),
        size: u64,
        path: &Path,
        keep_frames: bool,
    ) -> Result<(Recording, Option<Error>), Error> {
        let fail = |problem| Error::Recording { path: path.display().to_string(), problem };
        let io = |e| Error::Io { path: path.display().to_string(), source: e };
        let mut magic = [0u8; 8];
        if file.read_exact(&mut magic).is_err() || magic != *mcap::MAGIC {
            return Err(fail(RecordingProblem::NotMcap));
        }
        let mut reading = Reading::new(path, keep_frames);
        // The signals alone: only the chunks that hold them, chosen by
        // topic from the file's own index, go through the reader. A file
        // without an index (one cut short) is read in full.
        let index = if keep_frames { None } else { summary(file, size) };
        let ended = match index {
            Some(summary) => {
                let small = [topics::SCENE, topics::PACKING, topics::MODES, topics::EVALUATION];
                let first =
                    |topic: &str| small.contains(&topic) || topic.ends_with("/drive") || topic.ends_with("/orbit");
                let mut ended = chunks(file, &summary, first, &mut reading)?;
                // Files written before the drive messages carried the
                // output have it only in the frames.
                let need: Vec<String> = reading.frames_needed();
                if matches!(ended, Ended::Footer) && !need.is_empty() {
                    ended = chunks(file, &summary, |t| need.iter().any(|n| n == t), &mut reading)?;
                }
                ended
            }
            None => {
                // From the start (the magic was read, the index may have been
                // looked for at the end).
                file.rewind().map_err(io)?;
                // Read whole (bounded by the file's size), so that the
                // chunks' records can be checked before the reader trusts them.
                let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
                file.read_to_end(&mut bytes).map_err(io)?;
                match super::guard::records_fit(&bytes, true) {
                    Ok(()) => pass(true, &mut bytes.as_slice(), &mut reading)?,
                    Err(e) => Ended::Broken(e),
                }
            }
        };
        let mut rec = reading.finish();
        let mut problem = match ended {
            Ended::Footer => None,
            Ended::Damage(cause) => Some(match cause {
                mcap::McapError::UnexpectedEof => RecordingProblem::Truncated { messages: rec.messages },
                cause => RecordingProblem::Corrupt { messages: rec.messages, cause: Box::new(cause) },
            }),
            Ended::Broken(detail) => Some(RecordingProblem::Invalid(detail)),
        };
        if rec.scene.is_none() {
            // Damage before the scene says what the file is: the damage is
            // the news. An intact file without a scene is someone else's.
            return Err(fail(
                problem.unwrap_or_else(|| RecordingProblem::Foreign(format!("no {} channel", topics::SCENE))),
            ));
        }
        if problem.is_none() && rec.evaluation.is_none() {
            problem = Some(RecordingProblem::Incomplete(topics::EVALUATION));
        }
        if let (Some(s), None) = (&rec.scene, &problem) {
            if s.schema_version > SCHEMA_VERSION {
                problem = Some(RecordingProblem::NewerSchema {
                    found: s.schema_version,
                    tool: s.tool_version.clone(),
                    supported: SCHEMA_VERSION,
                });
            }
        }
        if let (Some(s), None) = (&rec.scene, &problem) {
            // The scene is the recording's provenance: it must be one.
            if let Err(e) = crate::scene::Scene::from_toml(&s.toml, "/scene") {
                let why = match e {
                    Error::Scene { key: Some(key), message, .. } => format!("{key}: {message}"),
                    Error::Scene { message, .. } => message,
                    other => other.to_string(),
                };
                problem = Some(RecordingProblem::Invalid(format!("its /scene toml is not a valid scene: {why}")));
            }
        }
        for frames in rec.frames.values_mut() {
            frames.sort_by_key(|f| f.step);
        }
        for d in rec.drives.values_mut() {
            d.sort_by_key(|f| f.step);
        }
        Ok((rec, problem.map(fail)))
    }
}

/// The largest record, or decompressed chunk, the reader accepts: far above
/// what the writer makes (chunks of about 1 MB) and a bound on what a
/// damaged or hostile file can make it allocate.
const RECORD_LIMIT: usize = 1 << 28;

/// The most bytes asked of the file at once.
const READ_SIZE: usize = 1 << 20;

/// The mcap crate's linear reader, checking every chunk's CRC before its
/// records are read; `whole_file` false reads a run of records (chunks cut
/// out of a file) without the magic at either end.
fn linear(whole_file: bool) -> LinearReader {
    LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(!whole_file)
            .with_skip_end_magic(!whole_file)
            .with_check_finishes_after_end_magic(whole_file)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT),
    )
}

/// How a pass over a file's records ended.
enum Ended {
    /// At the footer (a whole file) or the end of the chunks fed.
    Footer,
    /// Where the mcap crate found the file damaged (cut short, a bad CRC, a
    /// record that does not parse).
    Damage(mcap::McapError),
    /// Where the records stop making sense as a recording.
    Broken(String),
}

/// Feed `source` to the [`linear`] reader and every record to `reading`, to
/// the end, or the damage.
fn pass(whole_file: bool, source: &mut impl Read, reading: &mut Reading) -> Result<Ended, Error> {
    let mut reader = linear(whole_file);
    use mcap::records::{op, Record};
    let mut footer = false;
    while let Some(event) = reader.next_event() {
        let step = match event {
            Err(e) => return Ok(Ended::Damage(e)),
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let buf = reader.insert(n.clamp(1, READ_SIZE));
                let read = match source.read(buf) {
                    Ok(k) => k,
                    Err(e) => return Ok(Ended::Damage(e.into())),
                };
                reader.notify_read(read);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => match opcode {
                op::MESSAGE if data.len() >= 22 => reading.message(u16::from_le_bytes([data[0], data[1]]), &data[22..]),
                op::SCHEMA | op::CHANNEL if !super::guard::lengths_fit(opcode, data) => {
                    return Ok(Ended::Broken(format!(
                        "a {} record claims more bytes than it holds",
                        if opcode == op::SCHEMA { "schema" } else { "channel" }
                    )))
                }
                op::SCHEMA | op::CHANNEL => match mcap::parse_record(opcode, data) {
                    Ok(r) => reading.record(&r),
                    Err(e) => return Ok(Ended::Damage(e)),
                },
                // The reader goes on past the footer to the end magic, and
                // finds any bytes after it.
                op::FOOTER => match mcap::parse_record(opcode, data) {
                    Ok(Record::Footer(_)) => {
                        footer = true;
                        Ok(())
                    }
                    Ok(_) => Ok(()),
                    Err(e) => return Ok(Ended::Damage(e)),
                },
                // Indexes, statistics and the rest: what they say is in the records read.
                _ => Ok(()),
            },
        };
        match step {
            Ok(()) => {}
            Err(ReadStop::Damage(e)) => return Ok(Ended::Broken(e)),
            Err(ReadStop::Fatal(e)) => return Err(e),
        }
    }
    // A whole file ends after its footer; a run of chunks fed without the
    // magic, at its last record.
    Ok(if footer || !whole_file { Ended::Footer } else { Ended::Damage(mcap::McapError::UnexpectedEof) })
}

/// The file's summary (its index) if it has a whole one, read with the mcap
/// crate's summary reader; `None` for a file cut short or without an index.
fn summary(file: &mut (impl Read + Seek), size: u64) -> Option<mcap::Summary> {
    if !super::guard::summary_fits(file, size, RECORD_LIMIT) {
        return None;
    }
    file.seek(SeekFrom::Start(0)).ok()?;
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_file_size(size).with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n.clamp(1, READ_SIZE))).ok()?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => reader.notify_seeked(file.seek(to).ok()?),
        }
    }
    let summary = reader.finish()?;
    // Every chunk the index names lies inside the file.
    let inside =
        |c: &mcap::records::ChunkIndex| c.chunk_start_offset.checked_add(c.chunk_length).is_some_and(|e| e <= size);
    summary.chunk_indexes.iter().all(inside).then_some(summary)
}

/// The chunks that hold a message on a topic `wanted` picks, in file order,
/// read from the file and fed, as one run of records, through the linear
/// reader (which decompresses them and checks their CRCs). The mcap crate's
/// indexed reader would pick the same chunks but checks no CRC. The
/// trajectories' chunks are neither read nor decompressed. Against the
/// hand-written reader of a mapped file this replaced, reading and
/// analysing a full-rate recording takes 11.2 against 6.8 ms in process
/// (`bench recording`, fastest of 5 passes, run back to back), and
/// `analyse` of 20 such files 1.21 times as long as a whole process
/// (median of 20 paired runs): the price of the library's CRC checks and
/// size limits and of reading instead of mapping (a file truncated while
/// it is read is an error, not a crash).
fn chunks(
    file: &mut (impl Read + Seek),
    summary: &mcap::Summary,
    wanted: impl Fn(&str) -> bool,
    reading: &mut Reading,
) -> Result<Ended, Error> {
    let channels: Vec<u16> = summary.channels.values().filter(|c| wanted(&c.topic)).map(|c| c.id).collect();
    let mut schemas: Vec<_> = summary.schemas.values().collect();
    schemas.sort_by_key(|s| s.id);
    for s in schemas {
        reading.schema(s.id, &s.name);
    }
    let mut all: Vec<_> = summary.channels.values().collect();
    all.sort_by_key(|c| c.id);
    for c in all {
        match reading.channel(c.id, &c.topic, c.schema.as_ref().map_or(0, |s| s.id)) {
            Ok(()) => {}
            Err(ReadStop::Damage(e)) => return Ok(Ended::Broken(e)),
            Err(ReadStop::Fatal(e)) => return Err(e),
        }
    }
    let mut picked: Vec<&mcap::records::ChunkIndex> = summary
        .chunk_indexes
        .iter()
        .filter(|c| c.message_index_offsets.keys().any(|id| channels.contains(id)))
        .collect();
    picked.sort_by_key(|c| c.chunk_start_offset);
    // Chunks do not overlap: an index naming one chunk many times would
    // otherwise make the buffer below many times the file's size.
    if let Some(w) = picked.windows(2).find(|w| w[0].chunk_start_offset + w[0].chunk_length > w[1].chunk_start_offset) {
        return Ok(Ended::Broken(format!(
            "the index's chunks at bytes {} and {} overlap",
            w[0].chunk_start_offset, w[1].chunk_start_offset
        )));
    }
    // Their bytes, read once into a buffer of their total length (at most
    // the file's: each chunk lies inside it, checked in `summary`, and none
    // overlaps another).
    let total: u64 = picked.iter().map(|c| c.chunk_length).sum();
    let mut run = vec![0u8; usize::try_from(total).unwrap_or(usize::MAX)];
    let mut at = 0;
    for c in picked {
        let io = |e| Error::Io { path: reading.path.display().to_string(), source: e };
        let len = c.chunk_length as usize;
        file.seek(SeekFrom::Start(c.chunk_start_offset)).map_err(io)?;
        file.read_exact(&mut run[at..at + len]).map_err(io)?;
        at += len;
    }
    // The picked chunks may hold other messages too: this pass reads only
    // those on the channels it picked, so that none is read twice.
    reading.only = Some(channels);
    if let Err(e) = super::guard::records_fit(&run, false) {
        return Ok(Ended::Broken(e));
    }
    let ended = pass(false, &mut run.as_slice(), reading);
    reading.only = None;
    ended
}

/// Why reading stopped early.
enum ReadStop {
    /// The records stop making sense here; what came before stays.
    Damage(String),
    /// The file is not a grainlogic recording at all.
    Fatal(Error),
}

impl From<String> for ReadStop {
    fn from(e: String) -> Self {
        ReadStop::Damage(e)
    }
}

impl From<Error> for ReadStop {
    fn from(e: Error) -> Self {
        ReadStop::Fatal(e)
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
    /// Steady solves of the case `labels[i]`.
    Orbit(usize),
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
    /// When set, only the messages on these channels are read.
    only: Option<Vec<u16>>,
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
            only: None,
            pending: BTreeMap::new(),
        }
    }

    /// The frames topics of the cases whose drive messages do not carry
    /// the output, which only the frames then hold.
    fn frames_needed(&self) -> Vec<String> {
        self.labels
            .iter()
            .zip(&self.cases)
            .filter(|(_, c)| !c.output_from_drive)
            .map(|(l, _)| topics::frames(l))
            .collect()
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
            mcap::records::Record::Schema { header, .. } => self.schema(header.id, &header.name),
            mcap::records::Record::Channel(c) => self.channel(c.id, &c.topic, c.schema_id)?,
            _ => {}
        }
        Ok(())
    }

    fn schema(&mut self, id: u16, name: &str) {
        self.schemas.insert(id, name.to_string());
    }

    fn channel(&mut self, id: u16, topic: &str, schema_id: u16) -> Result<(), ReadStop> {
        let role = match topic {
            topics::SCENE => Role::Scene,
            topics::PACKING => Role::Packing,
            topics::MODES => Role::Modes,
            topics::EVALUATION => Role::Evaluation,
            t => match t.split('/').collect::<Vec<_>>().as_slice() {
                ["", "case", label, "frames"] => Role::Frames(self.label(label)),
                ["", "case", label, "drive"] => Role::Drive(self.label(label)),
                ["", "case", label, "orbit"] => Role::Orbit(self.label(label)),
                _ => Role::Other,
            },
        };
        let id = usize::from(id);
        if self.roles.len() <= id {
            self.roles.resize(id + 1, None);
        }
        self.roles[id] = Some(role);
        if let Some(name) = self.schemas.get(&schema_id) {
            if !name.starts_with(PACKAGE) && self.rec.scene.is_none() {
                return Err(ReadStop::Fatal(Error::Recording {
                    path: self.path.display().to_string(),
                    problem: RecordingProblem::Foreign(format!(
                        "channel {topic} has schema {name:?}, expected {PACKAGE}.*"
                    )),
                }));
            }
        }
        Ok(())
    }

    fn message(&mut self, channel: u16, data: &[u8]) -> Result<(), ReadStop> {
        if self.only.as_ref().is_some_and(|only| !only.contains(&channel)) {
            return Ok(());
        }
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
                            &[],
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
                    case.more = vec![Vec::new(); d.more_outputs.len()];
                }
                case.push_drive(d.position.iter().copied(), d.output, &d.more_outputs);
                if self.keep_frames {
                    rec.drives.entry(self.labels[i].clone()).or_default().push(d.clone());
                }
            }
            Role::Orbit(i) => {
                let topic = topics::orbit(&self.labels[i]);
                let o: proto::Orbit = decode(path, &topic, n, data).map_err(fatal)?;
                rec.orbits.entry(self.labels[i].clone()).or_default().push(o);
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
            if !case.more.is_empty() {
                rec.more_outputs.insert(label.clone(), case.more);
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
    /// The further outputs' coordinates, one per drive message each (as
    /// many as the first drive message carries).
    more: Vec<Vec<f64>>,
}

impl CaseSignals {
    /// Add one drive message: each input's position (NaN for one the
    /// message lacks) and, if the drive messages carry it, the output and
    /// the further outputs (NaN for one the message lacks).
    fn push_drive(&mut self, mut positions: impl Iterator<Item = f64>, output: Option<f64>, more: &[f64]) {
        for s in &mut self.inputs {
            s.push(positions.next().unwrap_or(f64::NAN));
        }
        for (k, s) in self.more.iter_mut().enumerate() {
            s.push(more.get(k).copied().unwrap_or(f64::NAN));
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
/// the encoding is not understood. Measured against decoding each message
/// with prost into one reused message: `analyse` of 20 full-rate
/// recordings takes 0.90 times as long (median of 20 paired runs), so
/// the analyser keeps this scan.
/// A message with further outputs (field 7) is left to the decoder.
fn drive_signals(b: &[u8]) -> Option<(&[u8], Option<f64>)> {
    let (mut position, mut output) = (None, None);
    for f in fields(b) {
        match f? {
            (4, 2, p) if position.is_none() => position = Some(p),
            (6, 1, v) => output = Some(f64::from_le_bytes(v.try_into().ok()?)),
            (7, _, _) => return None,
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
