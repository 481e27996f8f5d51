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
use prost::Message as _;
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

/// The zstd level recordings are compressed with: a fast (negative) level.
/// The trajectories' mantissas hardly compress at any level (level 1 saves
/// 25%, this one 16%), while this level compresses four times faster and
/// decompresses five times faster (see `grainlogic bench recording`).
pub const DEFAULT_ZSTD_LEVEL: i32 = -5;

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

/// The error of an MCAP operation on `path` (built only when one occurs).
fn mcap_err<'a>(path: &'a Path, what: &'a str) -> impl Fn(mcap::McapError) -> Error + 'a {
    move |e| Error::Invalid(format!("{}: {what}: {e}", path.display()))
}

/// Nanoseconds of simulated time (1 unit = 1 s).
pub fn log_time(t: f64) -> u64 {
    (t * 1e9).round().max(0.0) as u64
}

/// Frames handed from the simulation to the writer thread in one go; each
/// block's drive messages and frames make a chunk each (about 0.5 MB of
/// frames at 30 disks).
const BLOCK_FRAMES: usize = 1024;

/// Blocks in flight between the simulation and the writer thread.
const BLOCKS_IN_FLIGHT: usize = 4;

/// Frames of the run, in the order the simulation produced them.
#[derive(Default)]
struct Block {
    lane: Vec<u8>,
    step: Vec<u64>,
    /// Per frame, every particle's x, then every y.
    xy: Vec<f64>,
}

impl Block {
    fn len(&self) -> usize {
        self.step.len()
    }
    fn clear(&mut self) {
        self.lane.clear();
        self.step.clear();
        self.xy.clear();
    }
}

/// The two per-step topics of a case.
#[derive(Clone, Copy)]
enum Topic {
    Drive,
    Frames,
}

/// What the writer thread is asked to do, in file order.
enum Job {
    /// An encoded message on a topic of a schema.
    Message { schema: &'static str, topic: String, time: u64, bytes: Vec<u8> },
    /// A run starts: its lanes' drive and frame channels.
    Start(Box<RunInfo>),
    /// Frames of the run.
    Frames(Block),
}

/// Writes one evaluation. Use as the evaluation's [`Observer`], then call
/// [`Recorder::finish`].
///
/// The simulation only copies each kept frame into a block; a writer thread
/// encodes the messages, compresses the chunks and writes the file, so the
/// two overlap.
pub struct Recorder {
    jobs: Option<std::sync::mpsc::SyncSender<Job>>,
    spare: std::sync::mpsc::Receiver<Block>,
    thread: Option<std::thread::JoinHandle<Result<u64, Error>>>,
    block: Block,
    path: PathBuf,
    tmp: PathBuf,
    every: usize,
    dt: f64,
    last_time: f64,
    packing_written: bool,
    scene: LoadedScene,
    genome: Genome,
    /// Bytes of message payload written (known after [`Recorder::finish`]).
    pub payload_bytes: u64,
}

/// The writer thread's side: the MCAP writer and the channels.
struct Sink {
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    tmp: PathBuf,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    lanes: Vec<(u16, u16)>,
    info: Option<RunInfo>,
    sequence: u32,
    buf: Vec<u8>,
    frame: proto::Frame,
    drive: proto::Drive,
    payload_bytes: u64,
}

impl Sink {
    fn channel(&mut self, schema: &'static str, topic: &str) -> Result<u16, Error> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let id = self
            .writer
            .add_channel(self.schemas[schema], topic, "protobuf", &BTreeMap::new())
            .map_err(mcap_err(&self.tmp, "channel"))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write_bytes(&mut self, channel: u16, time: u64, bytes: &[u8]) -> Result<(), Error> {
        self.sequence += 1;
        self.payload_bytes += bytes.len() as u64;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        self.writer.write_to_known_channel(&header, bytes).map_err(mcap_err(&self.tmp, "message"))
    }

    fn write<M: prost::Message>(&mut self, channel: u16, time: u64, msg: &M) -> Result<(), Error> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        msg.encode(&mut buf).expect("a Vec grows");
        let r = self.write_bytes(channel, time, &buf);
        self.buf = buf;
        r
    }

    fn job(&mut self, job: Job, spare: &std::sync::mpsc::Sender<Block>) -> Result<(), Error> {
        match job {
            Job::Message { schema, topic, time, bytes } => {
                let ch = self.channel(schema, &topic)?;
                self.write_bytes(ch, time, &bytes)
            }
            Job::Start(info) => {
                self.lanes.clear();
                for label in &info.labels {
                    let pair =
                        (self.channel("Drive", &topics::drive(label))?, self.channel("Frame", &topics::frames(label))?);
                    self.lanes.push(pair);
                }
                self.info = Some(*info);
                Ok(())
            }
            Job::Frames(mut block) => {
                let r = self.frames(&block);
                block.clear();
                // The simulation may have finished; then the block is not needed.
                let _ = spare.send(block);
                r
            }
        }
    }

    /// Write a block of frames: first every frame's drive message (which
    /// carries the output's coordinate), then the frames, each group in
    /// chunks of its own, so that a reader of the signals can skip the
    /// chunks of trajectories unread.
    fn frames(&mut self, block: &Block) -> Result<(), Error> {
        let info = self.info.take().expect("Start comes before frames");
        let n = info.x0.len();
        let r = (|| {
            for pass in [Topic::Drive, Topic::Frames] {
                for k in 0..block.len() {
                    let (lane, step) = (block.lane[k] as usize, block.step[k]);
                    let Some(&(drive_ch, frame_ch)) = self.lanes.get(lane) else { continue };
                    let (x, y) = block.xy[2 * n * k..2 * n * (k + 1)].split_at(n);
                    let along = |v: usize| match info.direction {
                        Direction::X => x[v],
                        Direction::Y => y[v],
                    };
                    let time = step as f64 * info.dt;
                    let t = log_time(time);
                    match pass {
                        Topic::Drive => {
                            let mut drive = std::mem::take(&mut self.drive);
                            drive.step = step;
                            drive.time = time;
                            drive.particle.clear();
                            drive.particle.extend(info.inputs.iter().map(|&i| i as u32));
                            drive.position.clear();
                            drive.position.extend(info.inputs.iter().map(|&i| along(i)));
                            drive.amplitude.clear();
                            drive.amplitude.extend_from_slice(&info.amplitudes[lane]);
                            drive.output = Some(along(info.output));
                            let r = self.write(drive_ch, t, &drive);
                            self.drive = drive;
                            r?;
                        }
                        Topic::Frames => {
                            let mut frame = std::mem::take(&mut self.frame);
                            frame.step = step;
                            frame.time = time;
                            frame.x.clear();
                            frame.x.extend_from_slice(x);
                            frame.y.clear();
                            frame.y.extend_from_slice(y);
                            let r = self.write(frame_ch, t, &frame);
                            self.frame = frame;
                            r?;
                        }
                    }
                }
                self.writer.flush().map_err(mcap_err(&self.tmp, "chunk"))?;
            }
            Ok(())
        })();
        self.info = Some(info);
        r
    }

    /// Write everything asked for, then close the file (still under its
    /// temporary name).
    fn run(
        mut self,
        jobs: std::sync::mpsc::Receiver<Job>,
        spare: std::sync::mpsc::Sender<Block>,
    ) -> Result<u64, Error> {
        let mut result = Ok(());
        for job in jobs {
            // After an error the rest is drained unwritten; the error is reported.
            if result.is_ok() {
                result = self.job(job, &spare);
            }
        }
        result?;
        self.writer.finish().map_err(mcap_err(&self.tmp, "cannot finish"))?;
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| Error::Io { path: self.tmp.display().to_string(), source: e.into_error() })?;
        drop(file);
        Ok(self.payload_bytes)
    }
}

impl Recorder {
    /// Start a recording of `genome` in `scene` at `path`, keeping every
    /// `every`-th frame.
    pub fn create(path: &Path, every: usize, scene: &LoadedScene, genome: &Genome) -> Result<Recorder, Error> {
        Recorder::create_with_level(path, every, scene, genome, Some(DEFAULT_ZSTD_LEVEL))
    }

    /// As [`Recorder::create`], with a zstd level (`None`: no compression;
    /// negative levels are zstd's fast levels).
    pub fn create_with_level(
        path: &Path,
        every: usize,
        scene: &LoadedScene,
        genome: &Genome,
        zstd_level: Option<i32>,
    ) -> Result<Recorder, Error> {
        if every == 0 {
            return Err(Error::Invalid("--record-every must be at least 1".into()));
        }
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::Io { path: dir.display().to_string(), source: e })?;
        }
        let tmp = crate::io::temp_name(path);
        let file = std::fs::File::create(&tmp).map_err(|e| Error::Io { path: tmp.display().to_string(), source: e })?;
        // The mcap crate hands the level to zstd as `level as i32`, so a
        // negative level passes through as its two's complement (tested:
        // a fast level gives a larger file than level 1).
        let opts = mcap::WriteOptions::new()
            .compression(zstd_level.map(|_| mcap::Compression::Zstd))
            .compression_level(zstd_level.unwrap_or(0) as u32)
            .compression_threads(0)
            .chunk_size(Some(1 << 20))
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
        let sink = Sink {
            writer,
            tmp: tmp.clone(),
            schemas,
            channels: BTreeMap::new(),
            lanes: Vec::new(),
            info: None,
            sequence: 0,
            buf: Vec::with_capacity(1024),
            frame: proto::Frame::default(),
            drive: proto::Drive::default(),
            payload_bytes: 0,
        };
        let (jobs, job_rx) = std::sync::mpsc::sync_channel(BLOCKS_IN_FLIGHT);
        let (spare_tx, spare) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("recording writer".into())
            .spawn(move || sink.run(job_rx, spare_tx))
            .map_err(|e| Error::Io { path: tmp.display().to_string(), source: e })?;
        let mut r = Recorder {
            jobs: Some(jobs),
            spare,
            thread: Some(thread),
            block: Block::default(),
            path: path.to_path_buf(),
            tmp,
            every,
            dt: 0.0,
            last_time: 0.0,
            packing_written: false,
            scene: scene.clone(),
            genome: genome.clone(),
            payload_bytes: 0,
        };
        r.message("Scene", topics::SCENE, 0, &scene_message(scene, genome));
        Ok(r)
    }

    /// Hand a job to the writer thread; if it has stopped, its error is
    /// reported by [`Recorder::finish`].
    fn send(&mut self, job: Job) {
        if let Some(jobs) = &self.jobs {
            if jobs.send(job).is_err() {
                self.jobs = None;
            }
        }
    }

    fn message<M: prost::Message>(&mut self, schema: &'static str, topic: &str, time: u64, msg: &M) {
        let bytes = msg.encode_to_vec();
        self.send(Job::Message { schema, topic: topic.to_string(), time, bytes });
    }

    fn flush_block(&mut self) {
        if self.block.len() == 0 {
            return;
        }
        let next = self.spare.try_recv().unwrap_or_default();
        let block = std::mem::replace(&mut self.block, next);
        self.send(Job::Frames(block));
    }

    /// Write the packing, modes and evaluation, close the file and give it
    /// its final name.
    ///
    /// The file is renamed into place but not synced to disk: a crash of
    /// this process leaves only the temporary file; a power cut right after
    /// can leave a truncated recording, which readers report as truncated.
    pub fn finish(mut self, ev: &Evaluator, e: &Evaluation, modes: Option<&Modes>) -> Result<PathBuf, Error> {
        self.flush_block();
        if !self.packing_written {
            self.write_packing(&e.relaxed.x, &e.relaxed.y);
        }
        if let Some(m) = modes {
            self.message("Modes", topics::MODES, 0, &modes_message(m));
        }
        let msg = evaluation_message(ev, e, self.every);
        let t = log_time(self.last_time);
        self.message("Evaluation", topics::EVALUATION, t, &msg);
        self.jobs = None;
        let thread = self.thread.take().expect("joined once");
        let result = match thread.join() {
            Ok(r) => r,
            Err(_) => Err(Error::Invalid(format!("{}: the recording's writer thread panicked", self.tmp.display()))),
        };
        match result {
            Ok(bytes) => self.payload_bytes = bytes,
            Err(e) => {
                let _ = std::fs::remove_file(&self.tmp);
                return Err(e);
            }
        }
        std::fs::rename(&self.tmp, &self.path)
            .map_err(|e| Error::Io { path: self.path.display().to_string(), source: e })?;
        Ok(self.path.clone())
    }

    fn write_packing(&mut self, x: &[f64], y: &[f64]) {
        let msg = packing_message(&self.scene, &self.genome, x, y);
        self.message("Packing", topics::PACKING, 0, &msg);
        self.packing_written = true;
    }
}

impl Observer for Recorder {
    fn start(&mut self, info: &RunInfo) {
        // The packing comes first, so readers know the ports before the frames.
        if !self.packing_written {
            self.write_packing(&info.x0, &info.y0);
        }
        self.flush_block();
        self.dt = info.dt;
        self.send(Job::Start(Box::new(info.clone())));
    }

    fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
        if !step.is_multiple_of(self.every) {
            return;
        }
        let b = &mut self.block;
        b.lane.push(lane as u8);
        b.step.push(step as u64);
        b.xy.extend_from_slice(x);
        b.xy.extend_from_slice(y);
        self.last_time = self.last_time.max(step as f64 * self.dt);
        if self.block.len() >= BLOCK_FRAMES {
            self.flush_block();
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // An unfinished recording never takes the final name.
        if let Some(thread) = self.thread.take() {
            self.jobs = None;
            let _ = thread.join();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The `/scene` message of `genome` in `scene`.
pub fn scene_message(scene: &LoadedScene, genome: &Genome) -> proto::Scene {
    proto::Scene {
        toml: scene.source.clone(),
        preset: scene.preset.clone().unwrap_or_default(),
        genome: genome.to_string(),
        tool_version: crate::VERSION.to_string(),
        origin: scene.origin.clone(),
        schema_version: SCHEMA_VERSION,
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
/// it would hold, with the evaluation: the messages, except the frames,
/// which are handed to `tap` (the viewer's live logger), if any.
pub fn in_memory(
    ev: &Evaluator,
    genome: &Genome,
    modes: bool,
    mut tap: Option<&mut dyn Observer>,
) -> Result<(Evaluation, Recording), Error> {
    /// Passes the tap the frames it wants and keeps the run's description;
    /// the signals come from the evaluation's traces afterwards.
    struct Collect<'t> {
        info: Option<RunInfo>,
        tap: Option<&'t mut dyn Observer>,
    }
    impl Observer for Collect<'_> {
        fn start(&mut self, info: &RunInfo) {
            self.info = Some(info.clone());
            if let Some(t) = self.tap.as_deref_mut() {
                t.start(info);
            }
        }
        fn wants(&self, step: usize) -> bool {
            self.tap.as_deref().is_some_and(|t| t.wants(step))
        }
        fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
            if let Some(t) = self.tap.as_deref_mut() {
                t.frame(lane, step, x, y);
            }
        }
    }
    let mut c = Collect { info: None, tap: tap.take() };
    let mut e = ev.evaluate(
        genome,
        crate::evaluate::Options { modes, keep_traces: true, observer: Some(&mut c), ..Default::default() },
    )?;
    let mut rec = Recording::default();
    let traces = e.traces.take().unwrap_or_default();
    if let Some(info) = &c.info {
        // What the frames would hold: the output as the run sampled it, and
        // the inputs where the drive put them (the same expression).
        let table = crate::dynamics::drive_table(info.omega, info.dt, info.steps);
        for (k, label) in info.labels.iter().enumerate() {
            let output = traces.output.iter().find(|(c, _)| c.label() == label).map(|(_, o)| o.clone());
            rec.outputs.insert(label.clone(), output.unwrap_or_default());
            let inputs = info
                .inputs
                .iter()
                .zip(info.amplitudes[k])
                .map(|(&i, a)| {
                    let base = if info.direction == Direction::Y { info.y0[i] } else { info.x0[i] };
                    crate::evaluate::drive_signal(base, a, &table)
                })
                .collect();
            rec.inputs.insert(label.clone(), inputs);
            rec.amplitudes.insert(label.clone(), info.amplitudes[k].to_vec());
        }
        rec.packing = Some(packing_message(&ev.loaded, genome, &info.x0, &info.y0));
    }
    rec.scene = Some(scene_message(&ev.loaded, genome));
    let m = traces.modes;
    if rec.packing.is_none() {
        rec.packing = Some(packing_message(&ev.loaded, genome, &e.relaxed.x, &e.relaxed.y));
    }
    rec.modes = m.as_ref().map(modes_message);
    rec.evaluation = Some(evaluation_message(ev, &e, 1));
    rec.path = PathBuf::from(format!("(live evaluation of {genome})"));
    Ok((e, rec))
}

/// The frames of one case as the viewer draws them: steps, times and
/// every particle's position in f32, frame after frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    /// Step of each frame.
    pub steps: Vec<u64>,
    /// Simulated time of each frame.
    pub times: Vec<f64>,
    /// `particles` positions per frame.
    pub positions: Vec<[f32; 2]>,
    /// Particles per frame.
    pub particles: usize,
}

impl Track {
    /// No frames yet, of `particles` particles each.
    pub fn new(particles: usize) -> Track {
        Track { particles, ..Track::default() }
    }

    /// Add a frame.
    pub fn push(&mut self, step: u64, time: f64, x: &[f64], y: &[f64]) {
        self.steps.push(step);
        self.times.push(time);
        self.positions.extend(x.iter().zip(y).map(|(&a, &b)| [a as f32, b as f32]));
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether there are no frames.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Frames `a..b`.
    pub fn range(&self, a: usize, b: usize) -> Track {
        let n = self.particles;
        Track {
            steps: self.steps[a..b].to_vec(),
            times: self.times[a..b].to_vec(),
            positions: self.positions[a * n..b * n].to_vec(),
            particles: n,
        }
    }

    /// Drop every frame.
    pub fn clear(&mut self) {
        self.steps.clear();
        self.times.clear();
        self.positions.clear();
    }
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
