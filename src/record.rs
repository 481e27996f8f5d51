//! Recordings: one evaluation in full as an MCAP file (chunked, zstd), with
//! protobuf messages described by `schemas/grainlogic/v1/grainlogic.proto`.
//!
//! The writer and the reader share the generated message types and the
//! topic names below, and are tested by round trips. The file is written
//! under a temporary name and renamed when complete.

use crate::dynamics::{Observer, RunInfo};
use crate::error::Error;
use crate::evaluate::{Evaluation, Evaluator};
use crate::genome::Genome;
use crate::modes::Modes;
use crate::scene::{Contrast, Direction, EffectName, LoadedScene, PairRule};
use crate::system::System;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The generated protobuf types of schema version 1.
#[allow(missing_docs)]
pub mod proto {
    include!(concat!(env!("OUT_DIR"), "/grainlogic.v1.rs"));
}

/// The encoded FileDescriptorSet of the schemas, stored in every Schema record.
pub const DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/descriptor_set.bin"));

/// The zstd level recordings are compressed with: the fastest, since the
/// trajectories' mantissas hardly compress (see `grainlogic bench recording`).
pub const DEFAULT_ZSTD_LEVEL: u32 = 1;

/// The schema version this build writes.
pub const SCHEMA_VERSION: u32 = 1;

/// Topic names.
pub mod topics {
    /// The scene.
    pub const SCENE: &str = "/scene";
    /// The relaxed packing.
    pub const PACKING: &str = "/packing";
    /// The modes.
    pub const MODES: &str = "/modes";
    /// The evaluation's results and settings.
    pub const EVALUATION: &str = "/evaluation";
    /// Drive topic of a case.
    pub fn drive(case: &str) -> String {
        format!("/case/{case}/drive")
    }
    /// Frames topic of a case.
    pub fn frames(case: &str) -> String {
        format!("/case/{case}/frames")
    }
}

const PACKAGE: &str = "grainlogic.v1";

fn schema_name(message: &str) -> String {
    format!("{PACKAGE}.{message}")
}

fn mcap_err(path: &Path, what: &str) -> impl Fn(mcap::McapError) -> Error {
    let (path, what) = (path.display().to_string(), what.to_string());
    move |e| Error::Invalid(format!("{path}: {what}: {e}"))
}

/// Nanoseconds of simulated time (1 unit = 1 s).
pub fn log_time(t: f64) -> u64 {
    (t * 1e9).round().max(0.0) as u64
}

/// Writes one evaluation. Use as the evaluation's [`Observer`], then call
/// [`Recorder::finish`].
pub struct Recorder {
    writer: Option<mcap::Writer<BufWriter<std::fs::File>>>,
    path: PathBuf,
    tmp: PathBuf,
    every: usize,
    schemas: BTreeMap<&'static str, u16>,
    lanes: Vec<Option<(u16, u16)>>,
    info: Option<RunInfo>,
    sequence: u32,
    last_time: f64,
    buf: Vec<u8>,
    frame: proto::Frame,
    drive: proto::Drive,
    packing_written: bool,
    scene: LoadedScene,
    genome: Genome,
    error: Option<Error>,
    /// Bytes of message payload written.
    pub payload_bytes: u64,
}

impl Recorder {
    /// Start a recording of `genome` in `scene` at `path`, keeping every
    /// `every`-th frame.
    pub fn create(path: &Path, every: usize, scene: &LoadedScene, genome: &Genome) -> Result<Recorder, Error> {
        Recorder::create_with_level(path, every, scene, genome, DEFAULT_ZSTD_LEVEL)
    }

    /// As [`Recorder::create`], with a zstd level (0: no compression).
    pub fn create_with_level(
        path: &Path,
        every: usize,
        scene: &LoadedScene,
        genome: &Genome,
        zstd_level: u32,
    ) -> Result<Recorder, Error> {
        if every == 0 {
            return Err(Error::Invalid("--record-every must be at least 1".into()));
        }
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::Io { path: dir.display().to_string(), source: e })?;
        }
        let tmp = crate::io::temp_name(path);
        let file = std::fs::File::create(&tmp).map_err(|e| Error::Io { path: tmp.display().to_string(), source: e })?;
        let opts = mcap::WriteOptions::new()
            .compression((zstd_level > 0).then_some(mcap::Compression::Zstd))
            .compression_level(zstd_level)
            .compression_threads(0)
            .chunk_size(Some(4 << 20))
            .profile("")
            .library(format!("grainlogic {}", crate::VERSION));
        let mut writer =
            opts.create(BufWriter::with_capacity(1 << 20, file)).map_err(mcap_err(&tmp, "cannot start"))?;
        let mut schemas = BTreeMap::new();
        for m in ["Scene", "Packing", "Modes", "Drive", "Frame", "Evaluation"] {
            let id =
                writer.add_schema(&schema_name(m), "protobuf", DESCRIPTOR_SET).map_err(mcap_err(&tmp, "schema"))?;
            schemas.insert(m, id);
        }
        let mut r = Recorder {
            writer: Some(writer),
            path: path.to_path_buf(),
            tmp,
            every,
            schemas,
            lanes: Vec::new(),
            info: None,
            sequence: 0,
            last_time: 0.0,
            buf: Vec::with_capacity(1024),
            frame: proto::Frame::default(),
            drive: proto::Drive::default(),
            packing_written: false,
            scene: scene.clone(),
            genome: genome.clone(),
            error: None,
            payload_bytes: 0,
        };
        let msg = proto::Scene {
            toml: scene.source.clone(),
            preset: scene.preset.clone().unwrap_or_default(),
            genome: genome.to_string(),
            tool_version: crate::VERSION.to_string(),
            origin: scene.origin.clone(),
            schema_version: SCHEMA_VERSION,
        };
        let ch = r.channel("Scene", topics::SCENE)?;
        r.write(ch, 0, &msg)?;
        Ok(r)
    }

    fn channel(&mut self, schema: &str, topic: &str) -> Result<u16, Error> {
        let w = self.writer.as_mut().expect("open");
        w.add_channel(self.schemas[schema], topic, "protobuf", &BTreeMap::new()).map_err(mcap_err(&self.tmp, "channel"))
    }

    fn write<M: prost::Message>(&mut self, channel: u16, time: u64, msg: &M) -> Result<(), Error> {
        self.buf.clear();
        msg.encode(&mut self.buf).expect("a Vec grows");
        self.sequence += 1;
        self.payload_bytes += self.buf.len() as u64;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        let w = self.writer.as_mut().expect("open");
        match w.write_to_known_channel(&header, &self.buf) {
            Ok(()) => Ok(()),
            Err(e) => Err(mcap_err(&self.tmp, "message")(e)),
        }
    }

    /// Write the packing, modes and evaluation, close the file and give it
    /// its final name.
    pub fn finish(mut self, ev: &Evaluator, e: &Evaluation, modes: Option<&Modes>) -> Result<PathBuf, Error> {
        if let Some(err) = self.error.take() {
            return Err(err);
        }
        if !self.packing_written {
            self.write_packing(&e.relaxed.x, &e.relaxed.y)?;
        }
        if let Some(m) = modes {
            let ch = self.channel("Modes", topics::MODES)?;
            self.write(ch, 0, &modes_message(m))?;
        }
        let msg = evaluation_message(ev, e, self.every);
        let ch = self.channel("Evaluation", topics::EVALUATION)?;
        let t = log_time(self.last_time);
        self.write(ch, t, &msg)?;
        let mut w = self.writer.take().expect("open");
        w.finish().map_err(mcap_err(&self.tmp, "cannot finish"))?;
        let file = w
            .into_inner()
            .into_inner()
            .map_err(|e| Error::Io { path: self.tmp.display().to_string(), source: e.into_error() })?;
        file.sync_all().map_err(|e| Error::Io { path: self.tmp.display().to_string(), source: e })?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path)
            .map_err(|e| Error::Io { path: self.path.display().to_string(), source: e })?;
        Ok(self.path.clone())
    }

    fn frame_inner(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) -> Result<(), Error> {
        if !step.is_multiple_of(self.every) {
            return Ok(());
        }
        let info = self.info.as_ref().expect("start() comes first");
        let Some((drive_ch, frame_ch)) = self.lanes.get(lane).copied().flatten() else {
            return Ok(());
        };
        let time = step as f64 * info.dt;
        let t = log_time(time);
        let mut drive = std::mem::take(&mut self.drive);
        drive.step = step as u64;
        drive.time = time;
        drive.particle.clear();
        drive.particle.extend(info.inputs.iter().map(|&i| i as u32));
        drive.position.clear();
        drive.position.extend(info.inputs.iter().map(|&i| match info.direction {
            Direction::X => x[i],
            Direction::Y => y[i],
        }));
        drive.amplitude.clear();
        drive.amplitude.extend_from_slice(&info.amplitudes[lane]);
        let r = self.write(drive_ch, t, &drive);
        self.drive = drive;
        r?;
        let mut frame = std::mem::take(&mut self.frame);
        frame.step = step as u64;
        frame.time = time;
        frame.x.clear();
        frame.x.extend_from_slice(x);
        frame.y.clear();
        frame.y.extend_from_slice(y);
        let r = self.write(frame_ch, t, &frame);
        self.frame = frame;
        r?;
        self.last_time = self.last_time.max(time);
        Ok(())
    }

    fn write_packing(&mut self, x: &[f64], y: &[f64]) -> Result<(), Error> {
        let msg = packing_message(&self.scene, &self.genome, x, y);
        let ch = self.channel("Packing", topics::PACKING)?;
        self.write(ch, 0, &msg)?;
        self.packing_written = true;
        Ok(())
    }
}

impl Observer for Recorder {
    fn start(&mut self, info: &RunInfo) {
        // The packing comes first, so readers know the ports before the frames.
        if !self.packing_written {
            if let Err(e) = self.write_packing(&info.x0, &info.y0) {
                self.error.get_or_insert(e);
            }
        }
        let mut lanes = Vec::new();
        for label in &info.labels {
            let pair =
                match (self.channel("Drive", &topics::drive(label)), self.channel("Frame", &topics::frames(label))) {
                    (Ok(d), Ok(f)) => Some((d, f)),
                    (Err(e), _) | (_, Err(e)) => {
                        self.error.get_or_insert(e);
                        None
                    }
                };
            lanes.push(pair);
        }
        self.lanes = lanes;
        self.info = Some(info.clone());
    }

    fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.frame_inner(lane, step, x, y) {
            self.error = Some(e);
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // An unfinished recording never takes the final name.
        if self.writer.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The `/packing` message of the run starting at `(x, y)`.
pub fn packing_message(loaded: &LoadedScene, genome: &Genome, x: &[f64], y: &[f64]) -> proto::Packing {
    let scene = &loaded.scene;
    let sys = System::new(scene, genome);
    proto::Packing {
        x: x.to_vec(),
        y: y.to_vec(),
        radius: sys.radius.clone(),
        mass: sys.mass.clone(),
        stiffness: sys.stiffness.clone(),
        lx: sys.boundary.lx,
        ly: sys.boundary.ly,
        periodic_x: sys.boundary.periodic_x,
        contrast: match scene.material.contrast {
            Contrast::Mass => "mass".into(),
            Contrast::Stiffness => "stiffness".into(),
        },
        inputs: scene.ports.inputs.iter().map(|&i| i as u32).collect(),
        output: scene.ports.output as u32,
        direction: match scene.ports.direction {
            Direction::X => "x".into(),
            Direction::Y => "y".into(),
        },
        mode_effects: scene
            .mode_effects()
            .iter()
            .map(|m| {
                match m {
                    EffectName::Contact => "contact",
                    EffectName::Walls => "walls",
                    EffectName::Tether => "tether",
                }
                .to_string()
            })
            .collect(),
        tether_k: sys.effects.tether.unwrap_or(0.0),
        damping_b: sys.effects.damping.unwrap_or(0.0),
        pair_rule: match scene.material.pair_rule {
            PairRule::Series => "series".into(),
            PairRule::Mean => "mean".into(),
        },
    }
}

fn gap_message(g: Option<crate::modes::BandGap>) -> Option<proto::BandGap> {
    g.map(|b| proto::BandGap { width: b.width, low: b.low, high: b.high })
}

/// The `/modes` message.
pub fn modes_message(m: &Modes) -> proto::Modes {
    let (shapes, rows) = match &m.shapes {
        Some(s) => (s.as_slice().to_vec(), s.nrows() as u32),
        None => (Vec::new(), 0),
    };
    proto::Modes { frequencies: m.frequencies.clone(), band_gap: gap_message(m.band_gap), shapes, rows }
}

/// The `/evaluation` message of an evaluation recorded every `every` steps.
pub fn evaluation_message(ev: &Evaluator, e: &Evaluation, every: usize) -> proto::Evaluation {
    let est = ev.estimator_settings(e.dt);
    proto::Evaluation {
        gains: e.gains.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        fitness_name: e.fitness.name.clone(),
        fitness_value: e.fitness.value,
        estimator: e.estimator.clone(),
        window: est.window,
        settle: est.settle,
        omega: e.omega,
        amplitude: ev.scene().drive.amplitude,
        dt: e.dt,
        steps: e.steps as u64,
        record_every: every as u64,
        relaxations: e.work.relaxations as u64,
        cases: e.work.cases as u64,
        eigensolves: e.work.eigensolves as u64,
        work_steps: e.work.steps as u64,
        seconds: e.seconds,
        band_gap: gap_message(e.band_gap),
        result_json: serde_json::to_string(e).expect("serializable"),
    }
}

/// Evaluate `genome` and gather, in memory, what a full-rate recording of
/// it would hold (the same messages), with the evaluation.
pub fn in_memory(ev: &Evaluator, genome: &Genome, modes: bool) -> Result<(Evaluation, Recording), Error> {
    struct Collect {
        info: Option<RunInfo>,
        rec: Recording,
        scene: LoadedScene,
        genome: Genome,
    }
    impl Observer for Collect {
        fn start(&mut self, info: &RunInfo) {
            self.rec.packing = Some(packing_message(&self.scene, &self.genome, &info.x0, &info.y0));
            self.info = Some(info.clone());
        }
        fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
            let info = self.info.as_ref().expect("start() comes first");
            let label = info.labels[lane].clone();
            let time = step as f64 * info.dt;
            let along = |i: usize| if info.direction == Direction::Y { y[i] } else { x[i] };
            self.rec.drives.entry(label.clone()).or_default().push(proto::Drive {
                step: step as u64,
                time,
                particle: info.inputs.iter().map(|&i| i as u32).collect(),
                position: info.inputs.iter().map(|&i| along(i)).collect(),
                amplitude: info.amplitudes[lane].to_vec(),
            });
            self.rec.outputs.entry(label.clone()).or_default().push(along(info.output));
            self.rec.frames.entry(label).or_default().push(proto::Frame {
                step: step as u64,
                time,
                x: x.to_vec(),
                y: y.to_vec(),
            });
        }
    }
    let mut c = Collect { info: None, rec: Recording::default(), scene: ev.loaded.clone(), genome: genome.clone() };
    c.rec.scene = Some(proto::Scene {
        toml: ev.loaded.source.clone(),
        preset: ev.loaded.preset.clone().unwrap_or_default(),
        genome: genome.to_string(),
        tool_version: crate::VERSION.to_string(),
        origin: ev.loaded.origin.clone(),
        schema_version: SCHEMA_VERSION,
    });
    let mut e = ev.evaluate(
        genome,
        crate::evaluate::Options { modes, keep_traces: true, observer: Some(&mut c), ..Default::default() },
    )?;
    let m = e.traces.take().and_then(|t| t.modes);
    let mut rec = c.rec;
    if rec.packing.is_none() {
        rec.packing = Some(packing_message(&ev.loaded, genome, &e.relaxed.x, &e.relaxed.y));
    }
    rec.modes = m.as_ref().map(modes_message);
    rec.evaluation = Some(evaluation_message(ev, &e, 1));
    rec.path = PathBuf::from(format!("(live evaluation of {genome})"));
    Ok((e, rec))
}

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
    /// `/case/<label>/drive`, by case label.
    pub drives: BTreeMap<String, Vec<proto::Drive>>,
    /// The output particle's coordinate along the drive direction, by case
    /// label, one per frame (always read, also when `frames` is skipped).
    pub outputs: BTreeMap<String, Vec<f64>>,
    /// Messages read.
    pub messages: usize,
}

fn decode<M: prost::Message + Default>(path: &Path, topic: &str, n: usize, data: &[u8]) -> Result<M, Error> {
    M::decode(data)
        .map_err(|e| Error::Invalid(format!("{}: message {n} on {topic} does not decode: {e}", path.display())))
}

impl Recording {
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
        let bytes = std::fs::read(path).map_err(|e| Error::Io { path: path.display().to_string(), source: e })?;
        if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
            return Err(Error::Invalid(format!("{}: not an MCAP file (no MCAP magic at the start)", path.display())));
        }
        let mut rec = Recording { path: path.to_path_buf(), ..Recording::default() };
        let complete = bytes.len() >= 16 && &bytes[bytes.len() - 8..] == mcap::MAGIC;
        let mut stream = mcap::read::RawMessageStream::new_with_options(
            &bytes,
            mcap::read::Options::IgnoreEndMagic | mcap::read::Options::ValidateChunkCrcs,
        )
        .map_err(mcap_err(path, "unreadable"))?;
        let mut problem = None;
        // Frames that arrive before the packing (which names the output) are decoded whole.
        let mut pending: BTreeMap<String, Vec<proto::Frame>> = BTreeMap::new();
        loop {
            let raw = match stream.next() {
                None => break,
                Some(Ok(m)) => m,
                Some(Err(e)) => {
                    problem = Some(format!(
                        "{}: truncated or corrupt after {} intact messages: {e}",
                        path.display(),
                        rec.messages
                    ));
                    break;
                }
            };
            let Some(channel) = stream.get_channel(raw.header.channel_id) else {
                problem = Some(format!(
                    "{}: message {} names an unknown channel {}",
                    path.display(),
                    rec.messages + 1,
                    raw.header.channel_id
                ));
                break;
            };
            rec.messages += 1;
            let topic = channel.topic.as_str();
            if let Some(s) = &channel.schema {
                if !s.name.starts_with(PACKAGE) && rec.scene.is_none() {
                    return Err(Error::Invalid(format!(
                        "{}: not a grainlogic recording (channel {topic} has schema {:?}, expected {PACKAGE}.*)",
                        path.display(),
                        s.name
                    )));
                }
            }
            let n = rec.messages;
            let data: &[u8] = &raw.data;
            match topic {
                topics::SCENE => rec.scene = Some(decode(path, topic, n, data)?),
                topics::PACKING => rec.packing = Some(decode(path, topic, n, data)?),
                topics::MODES => rec.modes = Some(decode(path, topic, n, data)?),
                topics::EVALUATION => rec.evaluation = Some(decode(path, topic, n, data)?),
                t => {
                    let parts: Vec<&str> = t.split('/').collect();
                    match parts.as_slice() {
                        ["", "case", label, "frames"] => {
                            let port = rec.packing.as_ref().map(|p| (p.output as usize, p.direction == "y"));
                            match (keep_frames, port) {
                                (false, Some((out, along_y))) => {
                                    let v = match frame_coordinate(data, out, along_y) {
                                        Some(v) => v,
                                        None => {
                                            let f: proto::Frame = decode(path, topic, n, data)?;
                                            let s = if along_y { &f.y } else { &f.x };
                                            s.get(out).copied().unwrap_or(f64::NAN)
                                        }
                                    };
                                    rec.outputs.entry(label.to_string()).or_default().push(v);
                                }
                                (true, _) => {
                                    let f: proto::Frame = decode(path, topic, n, data)?;
                                    rec.frames.entry(label.to_string()).or_default().push(f);
                                }
                                (false, None) => {
                                    let f: proto::Frame = decode(path, topic, n, data)?;
                                    pending.entry(label.to_string()).or_default().push(f);
                                }
                            }
                        }
                        ["", "case", label, "drive"] => {
                            let d: proto::Drive = decode(path, topic, n, data)?;
                            rec.drives.entry(label.to_string()).or_default().push(d);
                        }
                        _ => {}
                    }
                }
            }
        }
        if let Some(p) = &rec.packing {
            let (out, along_y) = (p.output as usize, p.direction == "y");
            let coordinate =
                |f: &proto::Frame| (if along_y { &f.y } else { &f.x }).get(out).copied().unwrap_or(f64::NAN);
            for (label, frames) in pending.iter().chain(rec.frames.iter()) {
                if !rec.outputs.contains_key(label) || keep_frames {
                    rec.outputs.insert(label.clone(), frames.iter().map(coordinate).collect());
                }
            }
        }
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

/// The coordinate of particle `i` in an encoded `Frame` (packed `x` is field
/// 3, packed `y` field 4), read without decoding the message; `None` when the
/// encoding is not the packed one (then the message is decoded whole).
fn frame_coordinate(mut b: &[u8], i: usize, along_y: bool) -> Option<f64> {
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
    let want = if along_y { 4 } else { 3 };
    while !b.is_empty() {
        let key = varint(&mut b)?;
        let (field, wire) = (key >> 3, key & 7);
        match wire {
            0 => {
                varint(&mut b)?;
            }
            1 => b = b.get(8..)?,
            2 => {
                let len = varint(&mut b)? as usize;
                let body = b.get(..len)?;
                if field == want {
                    let bytes = body.get(8 * i..8 * i + 8)?;
                    return Some(f64::from_le_bytes(bytes.try_into().ok()?));
                }
                b = &b[len..];
            }
            5 => b = b.get(4..)?,
            _ => return None,
        }
    }
    None
}

/// Evaluate `genome` once more, with modes, and record it in full at `path`.
pub fn record_design(ev: &Evaluator, genome: &Genome, path: &Path, every: usize) -> Result<Evaluation, Error> {
    let mut rec = Recorder::create(path, every, &ev.loaded, genome)?;
    let mut e = ev.evaluate(
        genome,
        crate::evaluate::Options { modes: true, keep_traces: true, observer: Some(&mut rec), ..Default::default() },
    )?;
    let modes = e.traces.take().and_then(|t| t.modes);
    rec.finish(ev, &e, modes.as_ref())?;
    Ok(e)
}
