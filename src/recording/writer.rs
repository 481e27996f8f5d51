//! The writer: one evaluation as an MCAP file, encoded and compressed by a
//! thread of its own beside the simulation, written under a temporary name
//! and renamed when complete.

use super::messages::{evaluation_message, modes_message, orbit_messages, packing_message, scene_message};
use super::{log_time, proto, schema_name, topics, DEFAULT_ZSTD_LEVEL, DESCRIPTOR_SET};
use crate::error::Error;
use crate::evaluate::{Evaluation, Evaluator, Traces};
use crate::physics::dynamics::{Observer, RunInfo};
use crate::scene::genome::Genome;
use crate::scene::{Direction, LoadedScene};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The error of an MCAP operation on `path` (built only when one occurs).
fn mcap_err<'a>(path: &'a Path, what: &'a str) -> impl Fn(mcap::McapError) -> Error + 'a {
    move |e| Error::Invalid(format!("{}: {what}: {e}", path.display()))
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
                            drive.particle.extend(info.driven.iter().map(|&i| i as u32));
                            drive.position.clear();
                            drive.position.extend(info.driven.iter().map(|&i| along(i)));
                            drive.amplitude.clear();
                            drive.amplitude.extend_from_slice(&info.amplitudes[lane][..info.driven.len()]);
                            drive.output = Some(along(info.output));
                            drive.more_outputs.clear();
                            drive.more_outputs.extend(info.more_outputs.iter().map(|&i| along(i)));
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
        crate::io::remove_stale_temps(path);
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
        for m in ["Scene", "Packing", "Modes", "Drive", "Frame", "Orbit", "Evaluation"] {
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
    ///
    /// `traces` are the evaluation's (taken out of it): their modes, and a
    /// steady evaluation's solves, are written.
    pub fn finish(mut self, ev: &Evaluator, e: &Evaluation, traces: Option<&Traces>) -> Result<PathBuf, Error> {
        self.flush_block();
        if !self.packing_written {
            self.write_packing(&e.relaxed.x, &e.relaxed.y);
        }
        if let Some(m) = traces.and_then(|t| t.modes.as_ref()) {
            self.message("Modes", topics::MODES, 0, &modes_message(m));
        }
        for (case, o) in traces.iter().flat_map(|t| &t.orbits) {
            for m in orbit_messages(o) {
                self.message("Orbit", &topics::orbit(case.label()), 0, &m);
            }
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
